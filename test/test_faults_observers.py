"""Observers never stop the loop and losses never pass as success (separate processes): a visualizer
killed or stopped beyond the DDS lease, a recorder stopped beyond the lease, a killed plant. Each test
asserts what the product guarantees whatever the timing: exit codes by the documented rule, the node
named, the summary's LOST figure equal to reported minus recorded counts read from the bag, the
summary's ticks equal to the ticks in the bag. Waits poll bringup's output against deadlines; the
only timed wait is the length of a SIGSTOP (the fault itself), well beyond the 10 s lease."""
from __future__ import annotations

import json
import os
import re
import signal
import time

import pytest

from ros_support import OutputReader, end_process, kill_leftovers, pid_alive, start_bringup

from humanoid_gait import topics as T
from humanoid_gait.bag.reader import open_bag, raw_messages
from humanoid_gait.run_summary import print_summary, recorded_loss

def ros_slow(test):
    return pytest.mark.ros(pytest.mark.slow(test))

STARTUP_S = 300            # a loaded 2-core machine starts seven node processes slowly
END_S = 300
STOP_S = 15.0              # SIGSTOP length: beyond the Fast DDS lease (10 s)
TICK_NS = 10_000_000


def summary_of(out_dir, run):
    return json.loads((out_dir / f"{run}.summary.json").read_text())


def bag_of(summary) -> str:
    return summary["bag"] or summary["bag_part"]


def lost_from_bag(summary) -> dict[str, int]:
    """Reported minus recorded per topic, the recorded counts read from the bag itself."""
    counts = open_bag(bag_of(summary)).counts
    return {t: n - counts.get(t, 0) for t, n in summary["published"].items()
            if t in counts and n > counts.get(t, 0)}


def assert_loss_rule(summary, output) -> int:
    """The summary's LOST figure is what the bag shows; a loss fails the run with the LOST line."""
    lost = lost_from_bag(summary)
    assert summary["lost_by_topic"] == lost
    n = sum(lost.values())
    assert summary["lost_messages"] == n
    line = f"LOST {n} messages on {len(lost)} topics"
    if n:
        assert not summary["ok"] and line in output.splitlines(), output
    return n


def long_run(tmp_path, name, *args):
    proc = start_bringup(tmp_path, name, "--cycles", "0", "--seconds", "600", *args)
    out = OutputReader(proc)
    out.wait_for(r"\] tick +\d+", STARTUP_S)          # the loop is running
    return proc, out


def next_tick_line(out: OutputReader) -> None:
    """Wait until bringup prints a progress line after this moment: the loop still runs."""
    seen = len(out.lines)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if any(re.search(r"\] tick +\d+", line) for line in out.lines[seen:]):
            return
        out._drain(0.2)
    raise AssertionError(f"the loop made no progress:\n{out.text()}")


def stop_for(pid: int, seconds: float) -> None:
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)            # the fault: the process does not run for this long
    finally:
        os.kill(pid, signal.SIGCONT)


def run_with_fault(tmp_path, name, inject, *args):
    """A long run; `inject(out, pids)` once the loop runs; then, once the loop has made progress
    again, SIGINT (a clean stop at a tick boundary). (bringup's exit code, its output, the summary)."""
    proc, out = long_run(tmp_path, name, *args)
    pids = out.pids()
    try:
        inject(out, pids)
        next_tick_line(out)                            # the loop goes on
        proc.send_signal(signal.SIGINT)
        output = out.finish(END_S)
    finally:
        end_process(proc)
        kill_leftovers(pids.values())
    assert not any(pid_alive(pid) for pid in pids.values())
    return proc.returncode, output, summary_of(tmp_path, name)


def kill_visualizer(out, pids) -> None:
    os.kill(pids["visualizer"], signal.SIGKILL)
    out.wait_for(r"observer visualizer: process .* killed by SIGKILL", 60)


@ros_slow
@pytest.mark.fault(group="observers", attack="SIGKILL the visualizer mid-run")
def test_a_killed_visualizer_is_reported_and_the_run_goes_on(tmp_path, record_property):
    code, output, summary = run_with_fault(tmp_path, "vizkill", kill_visualizer)
    lost = assert_loss_rule(summary, output)
    record_property("lost", lost)
    assert summary["stop_reason"] == "SIGINT" and summary["ticks_from"] == "plant", output
    assert "visualizer" in summary["observer_faults"] and "visualizer" not in summary["node_failures"]
    # nothing the visualizer published is compared (it never reported); the loop lost nothing
    assert lost == 0 and code == 0 and summary["ok"], output


@ros_slow
@pytest.mark.fault(group="observers", attack="SIGSTOP the visualizer 15 s (beyond the DDS lease)")
def test_a_visualizer_stopped_beyond_the_lease_does_not_stop_the_loop(tmp_path, record_property):
    code, output, summary = run_with_fault(tmp_path, "vizstop", lambda out, pids: stop_for(pids["visualizer"], STOP_S))
    lost = assert_loss_rule(summary, output)
    record_property("lost", lost)
    # the loop reached its end (the plant's own report) and nothing was killed for the observer
    assert summary["stop_reason"] == "SIGINT" and summary["ticks_from"] == "plant" and summary["ticks"] > 0
    assert summary["lost"] == [] and summary["node_failures"] == {}, output
    assert code == (1 if lost else 0), output


@ros_slow
@pytest.mark.fault(group="observers", attack="SIGSTOP the recorder 15 s (beyond the DDS lease)")
def test_a_recorder_stopped_beyond_the_lease_fails_the_run_naming_it(tmp_path, record_property):
    code, output, summary = run_with_fault(tmp_path, "recstop", lambda out, pids: stop_for(pids["recorder"], STOP_S),
                                           "--no-viz")
    lost = assert_loss_rule(summary, output)
    record_property("lost", lost)
    assert code == 1 and not summary["ok"], output
    assert summary["failure"].startswith("recorder: "), summary["failure"]
    assert f"LOST {lost} messages on {len(summary['lost_by_topic'])} topics" in summary["failure"] \
        or "no end report" in summary["failure"]
    assert "Traceback" not in output


@ros_slow
@pytest.mark.fault(group="observers", attack="SIGKILL the plant mid-run")
def test_a_killed_plant_summary_counts_the_ticks_that_ran(tmp_path, record_property):
    proc, out = long_run(tmp_path, "plantkill", "--no-viz")
    pids = out.pids()
    try:
        out.wait_for(r"\] tick +([1-9]\d\d|\d{4,}) ", 120)
        os.kill(pids["plant"], signal.SIGKILL)
        output = out.finish(END_S)
    finally:
        end_process(proc)
        kill_leftovers(pids.values())
    summary = summary_of(tmp_path, "plantkill")
    assert proc.returncode == 1 and "plant" in summary["lost"] and "plant" in summary["node_failures"], output
    # the rule: the ticks the plant completed as the bag shows them (its last /plant/joint_accel + 1)
    records, _ = raw_messages(bag_of(summary), topics=[T.JOINT_ACCEL.name])
    assert summary["ticks_from"] == "bag"
    assert summary["ticks"] == max(r.log_time // TICK_NS for r in records) + 1 > 0
    # every live node's counts are exact: nothing published after its report (the bag would hold more
    # than reported: an input in flight when the abort cut the tick short), nothing lost
    lost = assert_loss_rule(summary, output)
    record_property("lost", lost)
    counts = open_bag(bag_of(summary)).counts
    assert {t: counts.get(t, 0) for t in summary["published"]} == summary["published"]
    assert lost == 0, summary["lost_by_topic"]


def test_a_loss_is_what_the_reports_say_minus_what_the_bag_holds(capsys):
    published = {"/clock": 1332, "/joint_states": 1332, "/viz/walker": 10, "/not/recorded": 5}
    recorded = {"/clock": 123, "/joint_states": 1332, "/viz/walker": 12}
    lost = recorded_loss(published, recorded)
    assert lost == {"/clock": 1209}                  # more than reported is no loss; unrecorded is not compared
    assert recorded_loss(published, None) == {}
    summary = {"run_name": "r", "mode": "processes", "ok": False, "failure": "LOST 1209 messages on 1 topics",
               "stop_reason": "SIGINT", "ticks": 1332, "t_end": 13.32, "cycles": 0, "phases": [],
               "wall_s": 1.0, "loop_wall_s": 1.0, "ticks_per_s": 1.0, "real_time_factor": 1.0, "real_time": False,
               "published": published, "lost_by_topic": lost, "observer_faults": {"visualizer": "died"}}
    print_summary(summary)
    lines = capsys.readouterr().out.splitlines()
    assert "LOST 1209 messages on 1 topics" in lines and "  lost 1209 of 1332 on /clock" in lines
    assert "  observer visualizer: died" in lines
