"""Parallel runs never collide: two bringups at once on one machine (own domain ids and run names) both
complete and write separate bags; a third that would share a domain or a bag with a running one is
refused before it starts anything."""
from __future__ import annotations

import json
import signal
import subprocess
import sys

import numpy as np
import pytest

from ros_support import REPO, OutputReader, end_process, kill_leftovers, private_domain_id, ros_env, start_bringup

from humanoid_gait.bag.reader import joint_positions, read_bag

pytestmark = pytest.mark.ros


def _complete(out_dir, name) -> dict:
    summary = json.loads((out_dir / f"{name}.summary.json").read_text())
    assert summary["ok"], summary
    contents = read_bag(out_dir / f"{name}.mcap")
    assert contents.check.ok, contents.check.describe()
    assert {t: len(v) for t, v in contents.messages.items()} == {t: n for t, n in summary["published"].items() if n}
    assert summary["lockstep_errors"] == {} and summary.get("rejected", {}) == {}
    summary["q"] = joint_positions(contents.messages["/joint_states"])[1]
    return summary


def _refused(out_dir, run_name, domain) -> str:
    proc = subprocess.run([sys.executable, "-m", "humanoid_gait.bringup", "--composed", "--bag-dir", str(out_dir),
                           "--run-name", run_name, "--domain-id", str(domain), "--max-ticks", "5"],
                          cwd=REPO, env=ros_env(domain), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert "started" not in proc.stdout
    return proc.stderr


def test_two_composed_runs_at_once(tmp_path):
    domain_a = private_domain_id()
    a = start_bringup(tmp_path, "par-a", "--composed", "--no-viz", "--cycles", "0", "--seconds", "600",
                      domain_id=domain_a)
    b = start_bringup(tmp_path, "par-b", "--composed", "--no-viz", "--cycles", "1")
    out_a, out_b = OutputReader(a), OutputReader(b)
    try:
        out_a.wait_for(r"all \d+ nodes ready", 120)
        # a third run in a's domain, or writing a's bag, is refused (exit 2, nothing started)
        assert f"ROS domain {domain_a} is in use by humanoid_gait run par-a" in _refused(tmp_path, "par-c", domain_a)
        assert "is being written by humanoid_gait run par-a" in _refused(tmp_path, "par-a", private_domain_id())
        output_b = out_b.finish(120)
        assert b.returncode == 0, output_b
        a.send_signal(signal.SIGTERM)
        output_a = out_a.finish(60)
        assert a.returncode == 0, output_a
    finally:
        end_process(a)
        end_process(b)
    sa, sb = _complete(tmp_path, "par-a"), _complete(tmp_path, "par-b")
    assert sa["domain_id"] != sb["domain_id"] and sa["bag"] != sb["bag"]
    n = min(len(sa["q"]), len(sb["q"]))
    assert n > 0 and np.max(np.abs(sa["q"][:n] - sb["q"][:n])) <= 1e-9     # same physics, no cross-talk


@pytest.mark.slow
def test_two_default_runs_at_once(tmp_path):
    runs = [start_bringup(tmp_path, name, "--no-viz", "--max-ticks", "60") for name in ("proc-a", "proc-b")]
    readers = [OutputReader(p) for p in runs]
    try:
        outputs = [r.finish(240) for r in readers]
    finally:
        for proc, reader in zip(runs, readers):
            end_process(proc)
            kill_leftovers(reader.pids().values())
    for proc, output in zip(runs, outputs):
        assert proc.returncode == 0, output
    sa, sb = _complete(tmp_path, "proc-a"), _complete(tmp_path, "proc-b")
    assert sa["ticks"] == sb["ticks"] == 60 and sa["domain_id"] != sb["domain_id"]
    assert np.max(np.abs(sa["q"] - sb["q"])) <= 1e-9
    assert set(sa["pids"].values()).isdisjoint(sb["pids"].values())
