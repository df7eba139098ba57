"""SIGTERM to bringup in the middle of a run: the bag is finalised and readable, no node survives."""
from __future__ import annotations

import json
import re
import signal
import time

import pytest
from ros_support import OutputReader, end_process, kill_leftovers, pid_alive, start_bringup

from humanoid_gait.bag.reader import read_bag, read_messages

pytestmark = pytest.mark.ros


def _wait_for_line(proc, pattern: str, deadline_s: float) -> list[str]:
    """Read bringup's output until a line matches (polling with a deadline)."""
    lines, deadline = [], time.monotonic() + deadline_s
    while time.monotonic() < deadline:
        line = proc.stdout.readline()
        if not line:
            break
        lines.append(line)
        if re.search(pattern, line):
            return lines
    raise AssertionError(f"no line matching {pattern!r} within {deadline_s} s:\n{''.join(lines)}")


@pytest.mark.slow
def test_sigterm_mid_run_finalises_bag_and_leaves_no_orphans(tmp_path):
    # a long run, so that SIGTERM lands while the loop is running
    proc = start_bringup(tmp_path, "sigterm", "--cycles", "0", "--seconds", "600")
    try:
        lines = _wait_for_line(proc, r"\] tick +\d+", 120.0)
        pids = {m.group(1): int(m.group(2)) for m in
                (re.search(r"started (\w+) \(pid (\d+)\)", line) for line in lines) if m}
        assert set(pids) == {"plant", "phase_selector", "reference_generator", "opc_controller",
                             "computed_torque", "visualizer", "recorder"}
        proc.send_signal(signal.SIGTERM)
        output, _ = proc.communicate(timeout=60)
    finally:
        end_process(proc)
    assert proc.returncode == 0, output
    summary = json.loads((tmp_path / "sigterm.summary.json").read_text())
    assert summary["stop_reason"] == "SIGTERM"
    assert 0 < summary["ticks"] < 60_000
    assert not [name for name, pid in pids.items() if pid_alive(pid)], "node processes outlived bringup"
    bag = tmp_path / "sigterm.mcap"
    assert bag.exists() and not (tmp_path / "sigterm.mcap.part").exists()
    msgs = read_messages(bag)
    recorded = {topic: len(items) for topic, items in msgs.items()}
    assert recorded == {t: n for t, n in summary["published"].items() if n}
    assert len(msgs["/joint_states"]) == summary["ticks"]


# A signal at other moments.
def _stopped_run_is_complete(tmp_path, name: str, signame: str) -> dict:
    """Exit 0, stop reason = the signal, the bag finalised and holding exactly what the nodes report
    they published."""
    summary = json.loads((tmp_path / f"{name}.summary.json").read_text())
    assert summary["ok"] and summary["stop_reason"] == signame, summary
    bag = tmp_path / f"{name}.mcap"
    assert bag.exists() and not (tmp_path / f"{name}.mcap.part").exists()
    contents = read_bag(bag)
    assert contents.check.ok, contents.check.describe()
    recorded = {topic: len(items) for topic, items in contents.messages.items()}
    assert recorded == {t: n for t, n in summary["published"].items() if n}
    assert summary["recorded"] == summary["published"]
    return summary


@pytest.mark.slow
def test_sigterm_during_start_up_before_tick_0(tmp_path):
    """SIGTERM as soon as the last node process is started (it is still importing): every node still
    comes up, sees the latched stop and ends; the bag holds exactly what was published. Usually that
    is nothing; when the latched stop reaches the plant only after it has begun tick 0, the run
    stops at the next tick boundary (a tick or two)."""
    proc = start_bringup(tmp_path, "early", "--no-viz")
    out = OutputReader(proc)
    try:
        out.wait_for(r"started plant \(pid \d+\)", 120)
        proc.send_signal(signal.SIGTERM)
        output = out.finish(90)
    finally:
        end_process(proc)
        kill_leftovers(out.pids().values())
    assert proc.returncode == 0, output
    summary = _stopped_run_is_complete(tmp_path, "early", "SIGTERM")
    assert summary["ticks"] <= 3, summary["ticks"]
    assert not [name for name, pid in out.pids().items() if pid_alive(pid)], "node processes outlived bringup"


def test_ctrl_c_mid_run_composed(tmp_path):
    proc = start_bringup(tmp_path, "ctrlc", "--composed", "--cycles", "0", "--seconds", "600")
    out = OutputReader(proc)
    try:
        out.wait_for(r"\] tick +\d+", 120)
        proc.send_signal(signal.SIGINT)
        output = out.finish(60)
    finally:
        end_process(proc)
    assert proc.returncode == 0, output
    summary = _stopped_run_is_complete(tmp_path, "ctrlc", "SIGINT")
    assert summary["ticks"] > 0
