"""Real-time tuning (humanoid_gait.realtime): the PM QoS wake-up latency request, SCHED_FIFO for a
whole child process, and a paced bringup that applies both to the loop's processes only."""
from __future__ import annotations

import os
import struct
import subprocess
import sys

import pytest

from humanoid_gait import realtime


def effective_wakeup_latency_us() -> int:
    """The kernel's current CPU wake-up latency limit: reading the PM QoS device gives the strictest
    request any process holds."""
    fd = os.open(realtime.PM_QOS_DEVICE, os.O_RDONLY)
    try:
        return struct.unpack("i", os.read(fd, 4))[0]
    finally:
        os.close(fd)


def test_the_wakeup_latency_request_is_held_or_refused_with_a_reason():
    fd, why = realtime.hold_wakeup_latency(0)
    if fd is None:
        assert realtime.PM_QOS_DEVICE in why
        pytest.skip(f"not permitted here: {why}")
    try:
        assert why == ""
        device = os.stat(realtime.PM_QOS_DEVICE)
        assert os.fstat(fd).st_rdev == device.st_rdev          # the request is open on the device
        assert effective_wakeup_latency_us() == 0               # and the kernel applies it
    finally:
        os.close(fd)


def test_fifo_priorities_are_checked_and_the_test_leaves_this_thread_as_it_was():
    assert realtime.fifo_permitted(0) == (False, "SCHED_FIFO priority 0 is outside 1..99")
    assert realtime.fifo_permitted(100)[0] is False
    # in a child on SCHED_BATCH: the verdict must match what the kernel allows, and the check must
    # restore the policy it found (not merely the default one)
    code = ("import os; from humanoid_gait import realtime as r; "
            "os.sched_setscheduler(0, os.SCHED_BATCH, os.sched_param(0)); "
            "ok, why = r.fifo_permitted(10); after = r.policy()\n"
            "try:\n    os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(10)); allowed = True\n"
            "except PermissionError:\n    allowed = False\n"
            "print(ok, allowed, after, repr(why))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    ok, allowed, after, why = out.stdout.strip().split(maxsplit=3)
    assert ok == allowed, out.stdout                  # permitted exactly when the kernel permits it
    assert after == "batch", out.stdout               # tried and undone
    assert (why == "''") if ok == "True" else ("not permitted" in why), out.stdout


def test_a_process_takes_the_fifo_priority_for_all_its_threads_once_set_up():
    """set_process_fifo: the threads running already (the middleware's) and the ones started later."""
    if not realtime.fifo_permitted(10)[0]:
        pytest.skip("SCHED_FIFO not permitted here")
    code = ("import os, threading, time; from humanoid_gait import realtime as r; seen = {}; go = threading.Event(); "
            "t = threading.Thread(target=lambda: (go.wait(), seen.update(early=r.policy()))); t.start(); "
            "print(r.policy()); r.set_process_fifo(10); go.set(); t.join(); later = []; "
            "u = threading.Thread(target=lambda: later.append(r.policy())); u.start(); u.join(); "
            "print(r.policy(), seen['early'], later[0])")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.split() == ["other", "fifo:10", "fifo:10", "fifo:10"]


@pytest.mark.ros
@pytest.mark.slow
def test_a_paced_run_tunes_the_loop_and_leaves_the_observers_alone(tmp_path):
    """bringup --real-time: every stage process at SCHED_FIFO 10, the recorder (and visualizer) at
    normal scheduling, the wake-up latency held; the summary says what was applied."""
    from ros_support import run_bringup
    fifo = realtime.fifo_permitted(10)[0]
    summary, output = run_bringup(tmp_path, "paced", "--real-time", "--seconds", "0.5")
    assert summary["ok"], output
    stages = ("plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque")
    sched = summary["sched"]
    assert {sched[s] for s in stages} == ({"fifo:10"} if fifo else {"other"}), sched
    assert sched["recorder"] == "other" and sched.get("visualizer", "other") == "other"
    tuning = summary["rt_tuning"]
    assert tuning["fifo_priority"] == (10 if fifo else 0)
    held = realtime.hold_wakeup_latency(0)
    if held[0] is not None:
        os.close(held[0])
        assert tuning["wakeup_latency_us"] == 0
    assert "real-time tuning:" in output
    # without --real-time nothing is tuned, unless asked for (--rt-tuning: a faster lockstep run)
    summary, output = run_bringup(tmp_path, "flat", "--seconds", "0.2")
    assert summary["ok"], output
    assert set(summary["sched"].values()) == {"other"} and summary["rt_tuning"] is None
    summary, output = run_bringup(tmp_path, "flat_tuned", "--seconds", "0.2", "--rt-tuning", "--rt-priority", "7")
    assert summary["ok"] and not summary["real_time"], output
    assert {summary["sched"][s] for s in stages} == ({"fifo:7"} if fifo else {"other"})
    assert summary["sched"]["recorder"] == "other"
