"""The ROS 2 graph reproduces the in-process runner, and its bag holds every message it published.

One bringup run per mode (separate processes, and composed in one process) serves all tests here.
"""
from __future__ import annotations

import numpy as np
import pytest

from ros_support import run_bringup

from humanoid_gait.bag.reader import array_payload, joint_positions, read_messages

pytestmark = pytest.mark.ros

CYCLES = 2
TICK_NS = 10_000_000


@pytest.fixture(scope="module")
def in_process_record():
    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation
    record = Simulation(load_config()).run(cycles=CYCLES)
    assert record.status == "ok", record.message
    return record


@pytest.fixture(scope="module", params=["processes", "composed"])
def graph_run(request, tmp_path_factory):
    out = tmp_path_factory.mktemp(f"bags-{request.param}")
    args = ["--cycles", str(CYCLES)] + (["--composed"] if request.param == "composed" else [])
    summary, output = run_bringup(out, f"graph-{request.param}", *args)
    return summary, output


def test_run_ended_cleanly(graph_run):
    summary, output = graph_run
    assert summary["ok"], output
    assert summary["cycles"] == CYCLES
    assert summary["stop_reason"] == f"{CYCLES} gait cycles"
    assert summary["lockstep_errors"] == {}
    assert summary["missing"] == {}


def test_observers_run_at_lower_priority_than_the_loop(graph_run):
    """The recorder's and the visualizer's processes yield the CPU to the loop's stages
    (config/nodes.yaml: nice 10); composed, every node shares bringup's process and nothing is
    reniced."""
    summary, _ = graph_run
    nice = summary["nice"]
    stages = ("plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque")
    assert set(stages) | {"recorder"} <= set(nice)
    assert {nice[s] for s in stages} == {0}
    assert nice["recorder"] == (10 if summary["mode"] == "processes" else 0)
    assert nice.get("visualizer", nice["recorder"]) == nice["recorder"]


def test_graph_reproduces_in_process_runner(graph_run, in_process_record):
    summary, _ = graph_run
    rec = in_process_record
    msgs = read_messages(summary["bag"], ["/joint_states", "/gait/phase"])
    stamps, q = joint_positions(msgs["/joint_states"])
    n = rec.n_ticks
    assert summary["ticks"] == n
    assert len(q) == n, "one joint state per tick of the in-process run"
    np.testing.assert_array_equal(stamps, np.arange(n) * TICK_NS)       # no tick skipped or repeated
    assert np.max(np.abs(q - rec["q"])) <= 1e-9
    phases = [int(array_payload(m)[2].reshape(-1)[0]) for _, m in msgs["/gait/phase"]]
    assert phases[:n] == [int(p) for p in rec["phase"]]
    from humanoid_gait.sim import summarize
    assert summary["phases"] == summarize(rec)["phases"]


def test_bag_decodes_and_counts_match(graph_run):
    summary, _ = graph_run
    msgs = read_messages(summary["bag"])          # rosbags decodes every message, or raises
    recorded = {topic: len(items) for topic, items in msgs.items()}
    published = {topic: n for topic, n in summary["published"].items() if n}
    assert recorded == published
    assert summary["recorded"] == summary["published"]
    for topic, items in msgs.items():
        log_times = [t for t, _ in items]
        assert log_times == sorted(log_times), topic
        assert all(t % TICK_NS == 0 for t in log_times), f"{topic}: log time off the tick grid"


def test_bag_layout_is_rosbag2_mcap(graph_run):
    from mcap.reader import make_reader
    summary, _ = graph_run
    with open(summary["bag"], "rb") as f:
        reader = make_reader(f)
        header = reader.get_header()
        info = reader.get_summary()
    assert header.profile == "ros2"
    assert info is not None and info.statistics.message_count == sum(summary["published"].values())
    assert {s.encoding for s in info.schemas.values()} == {"ros2msg"}
    assert {c.message_encoding for c in info.channels.values()} == {"cdr"}
    assert info.chunk_indexes and all(ci.compression in ("zstd", "lz4", "") for ci in info.chunk_indexes)
    joint_state = next(s for s in info.schemas.values() if s.name == "sensor_msgs/msg/JointState")
    text = joint_state.data.decode()
    assert "=" * 80 + "\nMSG: std_msgs/Header" in text and "MSG: builtin_interfaces/Time" in text
