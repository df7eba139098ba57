"""The example laws (examples/effort_pd, examples/task_pd) as a user installs and runs them: each is
pip-installed as its own package into a virtual environment layered on the project's, found through
its entry point, and walks >= 2 gait cycles in the ROS graph, in processes and composed. And what the
graph refuses: bad law parameters before start (exit 2 naming the key), a law breaking the loop
closure during the run (exit 1 naming the law)."""
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from ros_support import end_process, private_domain_id, ros_env, start_bringup

REPO = Path(__file__).resolve().parents[1]
HERE = Path(__file__).resolve().parent
EXAMPLES = ("effort_pd", "task_pd")          # the laws (the user_venv fixture also holds external_node)
RUN_TIMEOUT = 900.0            # s: start-up (>= 120 s on a loaded machine) plus two cycles


def _bringup(venv: Path, out: Path, name: str, *args: str) -> tuple[int, str]:
    domain = private_domain_id()
    env = ros_env(domain)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO), str(HERE)])     # the project (not its examples) and test laws
    proc = start_bringup(out, name, *args, domain_id=domain, env=env,
                         command=[str(venv / "bin" / "python"), "-m", "humanoid_gait.bringup"])
    try:
        output, _ = proc.communicate(timeout=RUN_TIMEOUT)
    finally:
        end_process(proc)
    return proc.returncode, output


@pytest.mark.ros
@pytest.mark.slow
def test_examples_are_installed_packages(user_venv):
    code = ("import importlib.metadata as m, json; print(json.dumps({e.name: e.value for e in "
            "m.entry_points(group='humanoid_gait.controllers')}))")
    out = subprocess.run([str(user_venv / "bin" / "python"), "-c", code], capture_output=True, text=True,
                         timeout=120, cwd="/", env=dict(os.environ, PYTHONPATH=str(REPO)), check=True).stdout
    found = json.loads(out.strip().splitlines()[-1])
    assert found["effort_pd"] == "effort_pd:EffortPD" and found["task_pd"] == "task_pd:TaskPD"


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.parametrize("law", EXAMPLES)
@pytest.mark.parametrize("mode", ["processes", "composed"])
def test_example_walks_in_the_graph(user_venv, tmp_path, law, mode):
    args = ["--no-viz", "--cycles", "2"] + (["--composed"] if mode == "composed" else []) + [f"controller:={law}"]
    if law == "task_pd":
        args.append("task_pd.wn:=24")                   # its own parameter, from the command line
    code, output = _bringup(user_venv, tmp_path, law, *args)
    assert code == 0, output
    assert "deprecated" not in output             # our key:=value options are not rcl's remaps
    summary = json.loads((tmp_path / f"{law}.summary.json").read_text())
    assert summary["ok"] and summary["mode"] == mode and summary["controller"] == law, output
    assert summary["cycles"] >= 2 and summary["lockstep_errors"] == {}
    from humanoid_gait.bag.rows import bag_config, read_run
    cfg, info, _, _ = bag_config(summary["bag"])
    assert info["controller"] == law
    rows = read_run(summary["bag"]).rows                  # the contract monitor's figures, per tick
    if law == "task_pd":                                 # the law's parameters, recorded in the bag
        assert cfg["task_pd"]["wn"] == 24.0 and cfg["task_pd"]["zeta"] == 1.0
        assert np.nanmax(rows["loop_violation"]) < 1e-6 and np.nanmax(rows["accel_residual"]) < 1e-6
    else:                                                # effort level: nothing to compare
        assert np.isnan(rows["accel_residual"]).all() and "u" not in rows


@pytest.mark.ros
@pytest.mark.slow
def test_bad_law_parameter_is_refused_before_start(user_venv, tmp_path):
    code, output = _bringup(user_venv, tmp_path, "bad", "controller:=task_pd", "task_pd.wn:=-1")
    assert code == 2, output
    assert "configuration error: task_pd.wn = -1: expected a number >= 0" in output
    assert not (tmp_path / "bad.logs").exists() and not (tmp_path / "bad.mcap").exists()


@pytest.mark.ros
@pytest.mark.slow
def test_a_law_breaking_the_loop_closure_fails_the_graph_run(user_venv, tmp_path):
    code, output = _bringup(user_venv, tmp_path, "loop", "--composed", "--no-viz", "--cycles", "1",
                            "controller:=loop_ignoring_controller:LoopIgnoring")
    assert code == 1, output
    assert "contract violation by law 'loop_ignoring' at tick 0 (LDS)" in output
