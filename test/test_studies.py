"""Parameter studies: the study file, sweep on the local pool and on Ray, resuming, tune, the report."""
from __future__ import annotations

import json
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from humanoid_gait.config import load_config
from humanoid_gait.study import spec as study_spec
from humanoid_gait.study.spec import StudyError, load_study, study_from_dict

REPO = Path(__file__).resolve().parents[1]
pytest.importorskip("pyarrow")

SWEEP = {   # 8 short real trials; the tiny joint-speed limit makes half of them diverge at once
    "name": "small",
    "parameters": {"walker.mass": {"values": [45.0, 60.0, 75.0, 90.0]},
                   "simulation.max_joint_speed": {"values": [100.0, 0.001]}},
    "seed": 5, "run": {"cycles": 1},
}
TOY_RUN = {"cycles": 1, "evaluator": "humanoid_gait.study.toy:quadratic",
           "options": {"x": "gait.speed_ss", "y": "gait.step_length", "x0": 0.3, "y0": 0.35}}


def write_study(path: Path, body: dict) -> Path:
    path.write_text(yaml.safe_dump(body))
    return path


def cli(*args: str) -> int:
    from humanoid_gait.cli import main
    return main(list(args))


def comparable(row: dict) -> dict:
    return {k: v for k, v in row.items() if k not in ("wall_time_s", "cpu_time_s", "worker")}


# --- the study file ---------------------------------------------------------------------------------
def test_grid_points_cover_every_combination_with_seeds_from_point_and_repeat():
    s = study_from_dict({"parameters": {"walker.mass": {"low": 40, "high": 100, "num": 3},
                                        "simulation.integrator": ["euler", "rk4"]}, "repeats": 2, "seed": 9})
    trials = s.trials()
    assert len(trials) == 12
    assert {(t.params["walker.mass"], t.params["simulation.integrator"]) for t in trials} == \
        {(m, i) for m in (40.0, 70.0, 100.0) for i in ("euler", "rk4")}
    assert len({t.seed for t in trials}) == 12
    assert trials[5].seed == study_spec.trial_seed(9, trials[5].point, trials[5].repeat)


def test_latin_hypercube_puts_one_sample_in_every_stratum():
    s = study_from_dict({"parameters": {"walker.mass": {"low": 40, "high": 100},
                                        "walker.height": {"low": 1.4, "high": 2.0}},
                         "sampling": "lhs", "samples": 10, "seed": 3})
    pts = s.points()
    for key, lo, hi in (("walker.mass", 40, 100), ("walker.height", 1.4, 2.0)):
        strata = sorted(int((p[key] - lo) / (hi - lo) * 10) for p in pts)
        assert strata == list(range(10))
    assert pts == s.points()                       # the seed alone decides them


def test_list_elements_and_scaled_values_resolve_against_the_base_config():
    s = study_from_dict({"parameters": {"opc.h_ss[3:6]": [5.0], "opc.r_ss": {"values": [2.0], "scale": True}}})
    cfg = s.config_for(s.points()[0])
    base = load_config()
    assert cfg["opc"]["h_ss"][3:6] == [5.0] * 3 and cfg["opc"]["h_ss"][:3] == base["opc"]["h_ss"][:3]
    assert cfg["opc"]["r_ss"] == [2.0 * v for v in base["opc"]["r_ss"]]


@pytest.mark.parametrize("body, words", [
    ({"parameters": {"walker.mas": [50]}}, "walker.mass"),
    ({"parameters": {"walker.mass": {"low": 100, "high": 40}}}, "low"),
    ({"parameters": {"walker.mass": [-5.0]}}, "walker.mass"),
    ({"sampling": "sobol"}, "sampling"),
    ({"run": {"cycles": 2, "seconds": 3}}, "cycles or seconds"),
    ({"colour": 1}, "colour"),
])
def test_a_wrong_study_file_is_one_line_naming_it_and_exit_2(tmp_path, capsys, body, words):
    with pytest.raises(StudyError, match=words.replace("[", r"\[")):
        study_from_dict(body)
    path = write_study(tmp_path / "bad.yaml", body)
    assert cli("sweep", str(path), "--out", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("humanoid-gait sweep:") and words in err[0]


# --- sweep: local pool, Ray, failures ---------------------------------------------------------------
@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    path = write_study(root / "small.yaml", SWEEP)
    assert cli("sweep", str(path), "--out", str(root / "local"), "--workers", "2") == 0
    from humanoid_gait.study.store import read_table
    return path, root, read_table(root / "local" / "results.parquet")


@pytest.mark.slow
def test_sweep_rows_hold_config_version_metrics_and_record_a_diverging_trial_as_failed(local_sweep):
    _, _, rows = local_sweep
    assert [r["trial"] for r in rows] == list(range(8))
    for r in rows:
        cfg = json.loads(r["config"])
        assert cfg["walker"]["mass"] == r["param.walker.mass"]
        assert cfg["simulation"]["max_joint_speed"] == r["param.simulation.max_joint_speed"]
        assert r["code_version"]
    ok = [r for r in rows if r["param.simulation.max_joint_speed"] == 100.0]
    bad = [r for r in rows if r["param.simulation.max_joint_speed"] == 0.001]
    assert all(r["status"] == "ok" and r["sustainable"] and r["cycles"] == 1 for r in ok)
    assert all(r["cost_of_transport"] > 0 and r["tracking_rms_m"] > 0 and r["peak_torque_max_Nm"] > 0
               and 0 < r["contact_feasible_fraction"] <= 1 for r in ok)
    assert all(r["status"] == "failed" and not r["sustainable"] and "diverging" in r["reason"] for r in bad)


@pytest.mark.slow
def test_the_same_sweep_on_a_local_ray_gives_identical_rows(local_sweep):
    pytest.importorskip("ray")
    path, root, local_rows = local_sweep
    assert cli("sweep", str(path), "--out", str(root / "ray"), "--engine", "ray", "--workers", "2") == 0
    from humanoid_gait.study.store import read_table
    ray_rows = read_table(root / "ray" / "results.parquet")
    assert [comparable(r) for r in ray_rows] == [comparable(r) for r in local_rows]


# --- resuming -----------------------------------------------------------------------------------------
def _journal(root: Path) -> list[dict]:
    return [json.loads(line) for line in (root / "journal.jsonl").read_text().splitlines()]


def _sessions(events: list[dict]) -> list[list[dict]]:
    out: list[list[dict]] = []
    for e in events:
        if e["event"] == "session":
            out.append([])
        else:
            out[-1].append(e)
    return out


@pytest.mark.slow
@pytest.mark.parametrize("stop", [signal.SIGKILL, signal.SIGINT], ids=["SIGKILL", "SIGINT"])
def test_an_interrupted_sweep_resumes_without_running_finished_trials_again(tmp_path, stop):
    gate = tmp_path / "gate"
    body = {"name": "toy", "parameters": {"gait.speed_ss": {"low": 0.1, "high": 0.5, "num": 4},
                                          "gait.step_length": {"values": [0.3, 0.4]}},
            "run": dict(TOY_RUN, options=dict(TOY_RUN["options"], gate_file=str(gate), gate_from=3))}
    path = write_study(tmp_path / "toy.yaml", body)
    out = tmp_path / "r"
    cmd = [sys.executable, "-m", "humanoid_gait.cli", "sweep", str(path), "--out", str(out), "--workers", "1"]
    proc = subprocess.Popen(cmd, cwd=REPO, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 180.0
        while len(list((out / "parts").glob("*.json"))) < 3:        # trials 0..2 pass, 3 waits at the gate
            assert proc.poll() is None and time.monotonic() < deadline, proc.communicate()[0]
            time.sleep(0.05)
        proc.send_signal(stop)
        output, _ = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    if stop == signal.SIGINT:
        assert proc.returncode == 1 and "interrupted" in output
    first = {int(p.stem) for p in (out / "parts").glob("*.json")}
    assert first == {0, 1, 2}
    gate.touch()
    assert subprocess.run(cmd, cwd=REPO, stdin=subprocess.DEVNULL, capture_output=True, timeout=300).returncode == 0
    sessions = _sessions(_journal(out))
    assert len(sessions) == 2
    resumed = sessions[1]
    assert {e["trial"] for e in resumed if e["event"] == "submit"} == set(range(3, 8))
    done_events = [e["trial"] for s in sessions for e in s if e["event"] == "done"]
    assert sorted(done_events) == list(range(8))                   # each trial finished exactly once
    from humanoid_gait.study.store import read_table
    rows = read_table(out / "results.parquet")
    assert [r["trial"] for r in rows] == list(range(8)) and all(r["status"] == "ok" for r in rows)


def test_a_results_directory_of_another_study_is_refused(tmp_path, capsys):
    a = write_study(tmp_path / "a.yaml", {"name": "a", "parameters": {"gait.speed_ss": [0.2]}, "run": TOY_RUN})
    b = write_study(tmp_path / "b.yaml", {"name": "b", "parameters": {"gait.speed_ss": [0.3]}, "run": TOY_RUN})
    assert cli("sweep", str(a), "--out", str(tmp_path / "r"), "--workers", "1") == 0
    capsys.readouterr()
    assert cli("sweep", str(b), "--out", str(tmp_path / "r"), "--workers", "1") == 2
    assert "another study" in capsys.readouterr().err


# --- tune -----------------------------------------------------------------------------------------------
def test_a_tune_objective_that_is_no_metric_is_refused_naming_it(tmp_path, capsys):
    body = {"parameters": {"opc.r_ss": {"low": 0.5, "high": 2.0, "scale": True}}, "run": {"cycles": 2},
            "tune": {"objective": "cost_of_transprot"}}
    path = write_study(tmp_path / "t.yaml", body)
    assert cli("tune", str(path), "--out", str(tmp_path / "r")) == 2
    err = capsys.readouterr().err
    assert "cost_of_transprot" in err and "did you mean cost_of_transport" in err


def _tune(tmp_path: Path, name: str, sampler: str, workers: int, batch: int, trials: int) -> Path:
    body = {"name": "toy-tune", "seed": 11,
            "parameters": {"gait.speed_ss": {"low": 0.1, "high": 0.5}, "gait.step_length": {"low": 0.2, "high": 0.6}},
            "run": TOY_RUN,
            "tune": {"sampler": sampler, "trials": trials, "batch": batch, "objective": "objective",
                     "pruner": "none", "constraints": [{"metric": "x", "max": 0.45}]}}
    path = write_study(tmp_path / f"{name}.yaml", body)
    assert cli("tune", str(path), "--out", str(tmp_path / name), "--workers", str(workers)) == 0
    return tmp_path / name


def _tried(root: Path) -> list:
    from humanoid_gait.study.store import read_table
    return [(r["trial"], r["param.gait.speed_ss"], r["param.gait.step_length"], r["optuna_value"])
            for r in read_table(root / "trials.parquet")]


@pytest.mark.slow
@pytest.mark.parametrize("sampler", ["tpe", "cmaes"])
def test_tune_finds_the_toy_optimum_and_writes_a_loadable_best_config(tmp_path, sampler):
    pytest.importorskip("optuna")
    root = _tune(tmp_path, "a", sampler, workers=1, batch=1, trials=60)
    cfg = load_config(root / "best.yaml")
    assert cfg["gait"]["speed_ss"] == pytest.approx(0.3, abs=0.03)
    assert cfg["gait"]["step_length"] == pytest.approx(0.35, abs=0.03)
    assert "humanoid-gait bringup --walker-config" in (root / "best.yaml").read_text()


@pytest.mark.slow
def test_tune_is_reproducible_from_the_seed_whatever_the_number_of_workers(tmp_path):
    pytest.importorskip("optuna")
    one = _tried(_tune(tmp_path, "w1", "tpe", workers=1, batch=2, trials=16))
    two = _tried(_tune(tmp_path, "w2", "tpe", workers=2, batch=2, trials=16))
    assert one == two and len(one) == 16
    assert len({t[1] for t in one}) == 16                           # it did sample, not repeat a point


def test_a_trial_worse_than_the_pruning_threshold_stops_at_that_cycle_with_its_intermediate_value():
    from humanoid_gait.study.trial import run_task
    body = {"parameters": {"walker.mass": [60.0]}, "run": {"cycles": 3}}
    trial = {"trial": 0, "point": 0, "repeat": 0, "seed": 1, "params": {"walker.mass": 60.0}}
    row = run_task({"study": body, "study_path": None, "trial": trial,
                    "prune": {"objective": "cost_of_transport", "direction": "minimize", "thresholds": {1: 0.0}}})
    assert row["status"] == "pruned" and row["cycles"] == 1
    (step, value), = json.loads(row["intermediate"])
    assert step == 1 and value > 0.0


def test_a_study_keeps_only_the_metrics_it_names():
    from humanoid_gait.study.trial import run_task
    with pytest.raises(StudyError, match="cost_of_transprot"):
        study_from_dict({"metrics": ["cost_of_transprot"]})
    body = {"parameters": {"walker.mass": [60.0]}, "run": {"cycles": 1}, "metrics": ["cost_of_transport"]}
    trial = {"trial": 0, "point": 0, "repeat": 0, "seed": 1, "params": {"walker.mass": 60.0}}
    row = run_task({"study": body, "study_path": None, "trial": trial})
    assert row["status"] == "ok" and row["cost_of_transport"] > 0 and row["cycles"] == 1
    assert "tracking_rms_m" not in row and "peak_torque_max_Nm" not in row


def test_a_plug_in_that_raises_is_an_error_row_not_a_crash():
    from humanoid_gait.study.trial import run_task
    body = {"parameters": {"walker.mass": [60.0]}, "run": {"cycles": 1, "evaluator": "humanoid_gait.study.toy:nothing"}}
    trial = {"trial": 0, "point": 0, "repeat": 0, "seed": 1, "params": {"walker.mass": 60.0}}
    row = run_task({"study": body, "study_path": None, "trial": trial})
    assert row["status"] == "error" and "nothing" in row["reason"]


# --- report ---------------------------------------------------------------------------------------------
@pytest.mark.slow
def test_the_report_heat_map_cells_are_the_share_of_sustainable_trials(local_sweep):
    from humanoid_gait.study.report import cell_grid, make_report, pareto_indices
    _, root, rows = local_sweep
    made = make_report(root / "local")
    for key in ("summary", "sustainable", "feasible", "pareto"):
        assert made[key].is_file() and made[key].stat().st_size > 0
    xs, ys, grid = cell_grid(rows, "walker.mass", "simulation.max_joint_speed",
                             lambda r: 1.0 if r["sustainable"] else 0.0)
    assert ys == [0.001, 100.0] and list(grid[0]) == [0.0] * 4 and list(grid[1]) == [1.0] * 4
    assert "failed 4, ok 4" in made["summary"].read_text()
    pts = np.array([[1.0, 3.0], [2.0, 2.0], [3.0, 3.0], [2.5, 1.0]])
    assert pareto_indices(pts) == [0, 1, 3]


@pytest.mark.ros
@pytest.mark.slow
def test_the_best_config_of_tune_runs_in_bringup(tmp_path):
    pytest.importorskip("optuna")
    from ros_support import run_bringup
    root = _tune(tmp_path, "b", "tpe", workers=1, batch=1, trials=8)
    summary, _ = run_bringup(tmp_path, "best", "--composed", "--no-viz", "--cycles", "1",
                             "--walker-config", str(root / "best.yaml"))
    assert summary["ok"] and summary["cycles"] == 1


@pytest.mark.slow
@pytest.mark.ros
@pytest.mark.slow
def test_graph_every_runs_that_trial_in_bringup_beside_the_in_process_run(tmp_path):
    from ros_support import private_domain_id
    body = {"name": "graph", "parameters": {"walker.mass": {"values": [70.0, 80.0]}},
            "run": {"cycles": 1, "graph_every": 2,
                    "graph_args": ["--composed", "--domain-id", str(private_domain_id())]}}
    path = write_study(tmp_path / "graph.yaml", body)
    assert cli("sweep", str(path), "--out", str(tmp_path / "r"), "--workers", "1") == 0
    from humanoid_gait.study.store import read_table
    first, second = read_table(tmp_path / "r" / "results.parquet")
    assert first["graph_status"] == "ok" and first["graph_cycles"] == first["cycles"] == 1
    assert first["graph_exit_code"] == 0
    assert second.get("graph_status") is None and second["status"] == "ok"


@pytest.mark.slow
def test_shipped_study_files_load():
    studies = sorted((REPO / "config" / "studies").glob("*.yaml"))
    assert {p.stem for p in studies} >= {"body_envelope_opc", "body_envelope_resolved_acceleration",
                                          "tune_opc_cot", "sensitivity_dt_integrator"}
    for p in studies:
        s = load_study(p)
        assert s.trials()
    env = load_study(REPO / "config" / "studies" / "body_envelope_opc.yaml")
    masses = {t.params["walker.mass"] for t in env.trials()}
    heights = {t.params["walker.height"] for t in env.trials()}
    assert min(masses) == 40 and max(masses) == 100 and min(heights) == 1.4 and max(heights) == 2.0


@pytest.mark.slow
def test_the_studies_benchmark_prints_throughput_and_overhead_per_engine(capsys):
    sys.path.insert(0, str(REPO))
    from benchmarks import studies
    assert studies.main(["--trials", "2", "--cycles", "1", "--no-ray"]) == 0
    out = capsys.readouterr().out
    for words in ("bare runner", "local 1 worker", "local speed-up", "local overhead", "local CPU overhead"):
        assert words in out
    assert "ray" not in out.split("\n", 1)[1]
