"""Faults of a running graph (separate processes): a numerical failure, a node killed, a node hung, bad
messages injected by a foreign publisher. Every run ends with every process gone and a readable bag.
Waits poll against deadlines (no sleeps)."""
from __future__ import annotations

import json
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.serialization import serialize_message
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Float64MultiArray

from ros_support import (REPO, OutputReader, end_process, kill_leftovers, pid_alive, private_domain_id, ros_env,
                         start_bringup)

from humanoid_gait.bag.reader import joint_positions, read_bag
from humanoid_gait import topics as T
from humanoid_gait.config import load_config
from humanoid_gait.model.names import JOINT_NAMES
from humanoid_gait.nodes import auth, codec
from humanoid_gait.nodes import contract as c
from humanoid_gait.sim import Simulation

pytestmark = pytest.mark.ros

TICK_NS = 10_000_000
STAGES = {"plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque", "recorder"}


def summary_of(out_dir, run):
    return json.loads((out_dir / f"{run}.summary.json").read_text())


def assert_no_orphans(pids: dict[str, int]) -> None:
    alive = {name: pid for name, pid in pids.items() if pid_alive(pid)}
    assert not alive, f"node processes outlived bringup: {alive}"


THESIS = REPO / "config" / "thesis.yaml"


def in_process_q(ticks: int, preset=None, **overrides):
    return Simulation(load_config(preset, overrides)).run(cycles=None, duration=ticks * 0.01)


def test_a_numerical_failure_stops_the_run_with_tick_phase_and_reason(tmp_path):
    # on the thesis gait, whose first single support is the fastest (the tick and joint are its own)
    proc = start_bringup(tmp_path, "diverge", "--no-viz", "--walker-config", str(THESIS),
                         "simulation.max_joint_speed:=2.0")
    out = OutputReader(proc)
    try:
        output = out.finish(180)
    finally:
        end_process(proc)
        kill_leftovers(out.pids().values())
    assert proc.returncode == 1, output
    reason = "numerical failure: tick 20, LSS: diverging state: theta7 at 3.3 rad/s (> simulation.max_joint_speed = 2)"
    assert f"FAILED: plant: {reason}" in output
    summary = summary_of(tmp_path, "diverge")
    assert not summary["ok"] and summary["ticks"] == 20 and summary["stop_reason"] == reason
    assert set(out.pids()) == STAGES
    assert_no_orphans(out.pids())
    # the bag is complete up to the failing tick: its inputs (joint state, phase, torques of tick 20),
    # but no results for it
    contents = read_bag(summary["bag"])
    assert contents.check.ok, contents.check.describe()
    recorded = {t: len(v) for t, v in contents.messages.items()}
    assert recorded == {t: n for t, n in summary["published"].items() if n}
    assert recorded["/joint_states"] == 21 and recorded["/control/torques"] == 21
    assert recorded["/plant/joint_accel"] == 20
    rec = in_process_q(40, THESIS, **{"simulation.max_joint_speed": 2.0})
    assert rec.status == "failed" and rec.n_ticks == 20
    _, q = joint_positions(contents.messages["/joint_states"])
    assert np.max(np.abs(q[:20] - rec["q"])) <= 1e-9


def test_a_stage_that_fails_ends_the_run_with_a_complete_bag(tmp_path):
    """The controller's system turns singular at tick 30 (a test control law, composed): the stage
    reports the failure, publishes nothing for that tick, bringup aborts; the plant stops in tick 30."""
    domain = private_domain_id()
    env = ros_env(domain)
    env["PYTHONPATH"] = os.pathsep.join([str(REPO / "test"), env.get("PYTHONPATH", "")])
    proc = start_bringup(tmp_path, "singular", "--composed", "--no-viz",
                         "controller:=failing_controller:SingularAfter30", domain_id=domain, env=env)
    out = OutputReader(proc)
    try:
        output = out.finish(120)
    finally:
        end_process(proc)
    assert proc.returncode == 1, output
    assert ("FAILED: opc_controller: numerical failure at tick 30: the OPC system is singular (rank 11 < 12)"
            in output)
    summary = summary_of(tmp_path, "singular")
    assert summary["ticks"] == 30 and summary["stop_reason"].startswith("aborted")
    contents = read_bag(summary["bag"])
    assert contents.check.ok, contents.check.describe()
    recorded = {t: len(v) for t, v in contents.messages.items()}
    assert recorded == {t: n for t, n in summary["published"].items() if n}
    assert recorded["/control/command_accel"] == 30 and recorded["/joint_states"] == 31


def _long_run(tmp_path, name, *args):
    proc = start_bringup(tmp_path, name, "--no-viz", "--cycles", "0", "--seconds", "600", *args)
    out = OutputReader(proc)
    out.wait_for(r"\] tick +\d+", 180)          # the loop is running
    return proc, out


def test_a_killed_node_ends_the_run_naming_it(tmp_path):
    proc, out = _long_run(tmp_path, "killed")
    pids = out.pids()
    try:
        assert set(pids) == STAGES
        os.kill(pids["reference_generator"], signal.SIGKILL)
        killed_at = time.monotonic()
        output = out.finish(60)
        took = time.monotonic() - killed_at
    finally:
        end_process(proc)
        kill_leftovers(pids.values())
    assert proc.returncode == 1, output
    assert f"FAILED: reference_generator: process (pid {pids['reference_generator']}) killed by SIGKILL" in output
    assert took < 30, f"bringup took {took:.1f} s to end the run"
    assert_no_orphans(pids)
    summary = summary_of(tmp_path, "killed")
    assert summary["lost"] == ["reference_generator"] and summary["ticks"] > 0
    contents = read_bag(summary["bag"])            # finalised, and holds what the live nodes published
    assert contents.check.ok, contents.check.describe()
    recorded = {t: len(v) for t, v in contents.messages.items()}
    for topic, n in summary["published"].items():
        assert recorded.get(topic, 0) == n, topic


def test_a_killed_recorder_leaves_a_readable_partial_bag(tmp_path):
    proc, out = _long_run(tmp_path, "norec")
    pids = out.pids()
    try:
        out.wait_for(r"\] tick +([2-9]\d\d|\d{4,}) ", 120)        # a few chunks written
        os.kill(pids["recorder"], signal.SIGKILL)
        output = out.finish(60)
    finally:
        end_process(proc)
        kill_leftovers(pids.values())
    assert proc.returncode == 1, output
    assert "FAILED: recorder: process" in output and "killed by SIGKILL" in output
    assert "bag not finalised" in output
    assert_no_orphans(pids)
    summary = summary_of(tmp_path, "norec")
    contents = read_bag(summary["bag_part"])
    check = contents.check
    assert check.truncated and 0 < len(contents.messages["/joint_states"]) <= summary["ticks"]
    assert "the file ends early" in check.describe()


@pytest.mark.slow
def test_a_hung_node_is_named_within_the_tick_timeout(tmp_path):
    proc, out = _long_run(tmp_path, "hung", "tick_timeout:=2.0")
    pids = out.pids()
    try:
        os.kill(pids["opc_controller"], signal.SIGSTOP)
        stopped_at = time.monotonic()
        output = out.finish(60)
        took = time.monotonic() - stopped_at
    finally:
        end_process(proc)
        kill_leftovers(pids.values())           # SIGCONT + SIGKILL if bringup left it
    assert proc.returncode == 1, output
    assert "FAILED: opc_controller: stopped responding" in output
    assert "no /control/command_accel for tick" in output and "within tick_timeout = 2 s" in output
    assert took < 2.0 + 15, f"bringup took {took:.1f} s to end the run"
    assert_no_orphans(pids)
    summary = summary_of(tmp_path, "hung")
    assert summary["lost"] == ["opc_controller"]
    stalled = {f["node"] for f in summary["faults"] if f["kind"] == "stalled"}
    assert {"computed_torque", "plant"} <= stalled and "opc_controller" not in stalled
    contents = read_bag(summary["bag"])
    assert contents.check.ok, contents.check.describe()
    assert len(contents.messages["/joint_states"]) >= summary["ticks"] > 0


def test_bad_messages_injected_into_a_running_graph_are_rejected_and_counted(tmp_path, monkeypatch):
    """A foreign publisher holding the run key (so its messages are authentic: what a buggy node of the
    run could send) sends, at the current tick, torques with a NaN and of the wrong size, an unknown
    phase, and a well-formed phase of the previous tick. Every receiving stage rejects and counts each one;
    the run goes on exactly as the in-process runner (the plant waits for the valid torques)."""


    domain = private_domain_id()
    monkeypatch.setenv("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    proc = start_bringup(tmp_path, "inject", "--no-viz", "--cycles", "0", "--seconds", "600", "--on-intrusion", "warn",
                         domain_id=domain)
    out = OutputReader(proc)
    batches, injected_at = 4, []
    ctx = Context()
    try:
        line = out.wait_for(rf"{auth.ENV_KEY_FILE}=\S+", 180)
        key = bytes.fromhex(Path(line.split("=", 1)[1].strip()).read_text())
        out.wait_for(r"all \d+ nodes ready", 180)
        rclpy.init(context=ctx, domain_id=domain)
        node = rclpy.create_node("injector", context=ctx, start_parameter_services=False, enable_rosout=False)
        executor = SingleThreadedExecutor(context=ctx)
        executor.add_node(node)
        clock = {"tick": -1}

        def on_clock(msg):
            clock["tick"] = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) // TICK_NS
        node.create_subscription(Clock, "/clock", on_clock, c.DATA_QOS)
        torques = node.create_publisher(Float64MultiArray, "/control/torques", c.DATA_QOS)
        phase = node.create_publisher(Float64MultiArray, "/gait/phase", c.DATA_QOS)
        signers = {torques: auth.DataSigner(key, "/control/torques"), phase: auth.DataSigner(key, "/gait/phase")}

        def publish(pub, msg):
            pub.publish(signers[pub].sign(serialize_message(msg)))

        def spin_until(condition, what, deadline_s=60.0):
            deadline = time.monotonic() + deadline_s
            while not condition():
                assert time.monotonic() < deadline, f"{what} within {deadline_s} s:\n{out.text()}"
                executor.spin_once(timeout_sec=0.01)

        # plant + recorder on the torques; plant, reference, controller, torque stage, recorder on the phase
        spin_until(lambda: torques.get_subscription_count() >= 2 and phase.get_subscription_count() >= 5
                   and clock["tick"] >= 0, "injector matched")
        joints = JOINT_NAMES
        for _ in range(batches):
            k = clock["tick"]
            publish(torques, codec.ArrayCodec(T.ArrayLayout((joints,))).encode(k, k * 0.01, [0.0] * 5 + [float("nan")] + [0.0] * 6))
            publish(torques, codec.ArrayCodec(T.ArrayLayout((joints[:11],))).encode(k, k * 0.01, np.zeros(11)))
            publish(phase, codec.ArrayCodec(T.PHASE_LAYOUT).encode(k, k * 0.01, [7]))
            publish(phase, codec.ArrayCodec(T.PHASE_LAYOUT).encode(k - 1, (k - 1) * 0.01, [0]))
            injected_at.append(k)
            spin_until(lambda: clock["tick"] >= k + 5, "ticks go on")
        spin_until(lambda: clock["tick"] >= injected_at[-1] + 30, "ticks go on after the injection")
        proc.send_signal(signal.SIGTERM)
        output = out.finish(60)
    finally:
        end_process(proc)
        kill_leftovers(out.pids().values())
        rclpy.try_shutdown(context=ctx)
    assert proc.returncode == 0, output
    summary = summary_of(tmp_path, "inject")
    assert summary["ok"] and summary["stop_reason"] == "SIGTERM", output
    assert {(i["node"], i["topic"]) for i in summary["intruders"]} >= {("injector", "/control/torques"),
                                                                         ("injector", "/gait/phase")}
    n = 2 * batches
    assert summary["rejected"] == {"plant": {"/control/torques": n, "/gait/phase": n},
                                   "reference_generator": {"/gait/phase": n},
                                   "opc_controller": {"/gait/phase": n},
                                   "computed_torque": {"/gait/phase": n}}, summary["rejections"]
    reasons = " ".join(summary["rejections"]["plant"])
    assert "non-finite value(s) at theta7" in reasons and "layout (11,), expected (12,)" in reasons
    assert "unknown phase 7.0" in reasons and "lockstep" in reasons
    assert "rejected input messages: plant 16" in output
    # the bag holds what was on the wire: every message of the graph plus the injected ones
    contents = read_bag(summary["bag"])
    recorded = {t: len(v) for t, v in contents.messages.items()}
    published = {t: k for t, k in summary["published"].items() if k}
    extra = {"/control/torques": n, "/gait/phase": n}
    assert recorded == {t: k + extra.get(t, 0) for t, k in published.items()}
    # and the run itself is unaffected
    ticks = summary["ticks"]
    assert ticks > injected_at[-1]
    stamps, q = joint_positions(contents.messages["/joint_states"])
    np.testing.assert_array_equal(stamps, np.arange(ticks) * TICK_NS)
    rec = in_process_q(ticks)
    assert rec.n_ticks == ticks and np.max(np.abs(q - rec["q"])) <= 1e-9
