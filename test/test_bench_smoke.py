"""Smoke test of `humanoid-gait bench --quick` (benchmarks/ of the checkout): the JSON it writes has the
expected keys and finite numbers. Nothing about speed is asserted (the figures and their targets are for
people to read)."""
import importlib.util
import json
import math
import shutil
import sys

import pytest

from humanoid_gait import cli
from ros_support import REPO

sys.path.insert(0, str(REPO))               # benchmarks/ ships with the checkout, not the package
from benchmarks import cli as bench  # noqa: E402
from benchmarks.common import SCHEMA  # noqa: E402
from benchmarks.graph_runs import bringup_available  # noqa: E402

CORE_KEYS = (
    "core.ticks", "core.cycles", "core.sim_s", "core.wall_s", "core.real_time_factor",
    "core.tick_s.all.median", "core.tick_s.all.p95",
    "core.tick_s.SS.median", "core.tick_s.SS.p95", "core.tick_s.DS.median", "core.tick_s.DS.p95",
    "core.stage_mean_s.plant_step", "core.stage_mean_s.opc", "core.stage_mean_s.computed_torque",
    "core.cpu.real_time_factor", "core.cpu.tick_s.all.mean", "core.cpu.tick_s.SS.mean", "core.cpu.tick_s.DS.mean",
    "core.cpu.stage_mean_s.plant_step", "core.cpu.stage_mean_s.computed_torque", "core.cpu.stage_mean_s.opc",
    "core.cpu.stage_mean_s.key_points", "core.cpu.stage_mean_s.reference",
    "core.cpu.ds_qp_per_ds_tick_s.build", "core.cpu.ds_qp_per_ds_tick_s.solve", "core.cpu.ds_qp_per_tick_s",
)
PINOCCHIO_KEYS = tuple(
    f"pinocchio.{kind}.{key}" for kind in ("SS", "DS")
    for key in ("ours_s.median", "pinocchio_s.median", "ratio_median", "max_rel_diff_qdd"))
ROS_KEYS = tuple(f"ros.{kind}.{mode}.ticks_per_s" for kind in ("graph", "empty", "empty_typed")
                 for mode in ("processes", "composed")) + tuple(
    f"ros.{ratio}.{mode}" for ratio in ("ratio", "ratio_typed") for mode in ("processes", "composed"))
REALTIME_KEYS = ("realtime.ticks", "realtime.deadline_misses", "realtime.jitter_s.median", "realtime.jitter_s.p99",
                 "realtime.jitter_s.max", "realtime.startup_to_first_tick_s", "realtime.first_tick_s",
                 "realtime.start_lateness_s.median", "realtime.start_lateness_s.p99", "realtime.start_lateness_s.max",
                 "realtime_delivery_floor.jitter_s.p99", "realtime_delivery_floor.start_lateness_s.p99")
FOOTPRINT_KEYS = ("footprint.bag_bytes_per_sim_s", "footprint.startup_to_first_tick_s",
                  "footprint.empty_node_peak_rss_bytes")
GRAPH_NODES = ("plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque", "recorder")


def _get(data, path):
    for key in path.split("."):
        assert isinstance(data, dict) and key in data, f"missing key {path!r} (at {key!r})"
        data = data[key]
    return data


def _assert_finite(data, paths):
    for path in paths:
        value = _get(data, path)
        assert isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value), \
            f"{path} = {value!r} is not a finite number"


def _assert_table(data):
    assert data["table"], "no table rows"
    for row in data["table"]:
        assert {"section", "figure", "shown", "target", "verdict"} <= set(row)
        if row.get("target_value") is not None and row.get("value") is not None:
            assert row["verdict"] in ("PASS", "MISS"), row


def _run(tmp_path, sections):
    out = tmp_path / "bench.json"
    rc = bench.main(["--quick", "--sections", sections, "--output", str(out), "--work-dir", str(tmp_path / "work")])
    assert rc == 0
    data = json.loads(out.read_text())
    assert data["schema"] == SCHEMA and data["quick"] is True
    for key in ("cpu_model", "logical_cpus", "python", "numpy"):
        assert data["machine"][key], key
    return data


def test_quick_core_and_pinocchio(tmp_path):
    have_pinocchio = importlib.util.find_spec("pinocchio") is not None
    data = _run(tmp_path, "core,pinocchio" if have_pinocchio else "core")
    assert data["core"]["status"] == "ok", data["core"]["message"]
    _assert_finite(data, CORE_KEYS)
    assert data["core"]["tick_s"]["SS"]["n"] > 0 and data["core"]["tick_s"]["DS"]["n"] > 0
    cpu = data["core"]["cpu"]
    assert cpu["ticks"] == data["core"]["ticks"]            # the CPU passes ran the same ticks
    # the QP is part of the computed torque's time, on the double-support ticks only
    assert 0.0 < cpu["ds_qp_per_ds_tick_s"]["total"] <= cpu["stage_mean_by_kind_s"]["computed_torque"]["DS"]
    assert cpu["stage_mean_by_kind_s"]["ds_qp_build"]["SS"] == 0.0
    # every stage of the tick is timed (a stage whose method was renamed would read 0 here)
    stages = {k: v for k, v in cpu["stage_mean_s"].items() if not k.startswith("ds_qp_")}
    assert all(v > 0.0 for v in stages.values()), stages
    shown = {row["figure"] for row in data["table"]}
    assert "real-time factor on CPU time (thread_time)" in shown
    assert "DS contact QP, CPU per DS tick (build + solve)" in shown
    if have_pinocchio:
        assert data["pinocchio"]["status"] == "ok", data["pinocchio"].get("message")
        _assert_finite(data, PINOCCHIO_KEYS)
    _assert_table(data)


@pytest.mark.ros
@pytest.mark.slow
def test_quick_ros_sections(tmp_path, cfg):
    available, reason = bringup_available()
    if not available:
        pytest.skip(f"ROS sections need the bringup: {reason}")
    data = _run(tmp_path, "ros,realtime")
    problems = data["ros"].get("problems") or []
    _assert_finite(data, ROS_KEYS)
    assert data["realtime"]["status"] == "ok", data["realtime"].get("message")
    _assert_finite(data, REALTIME_KEYS)
    floor = data["realtime_delivery_floor"]          # the probe saw every /clock of the floor's run
    ticks = round(data["settings"]["rt_seconds"] / cfg["simulation"]["dt"])
    assert floor["status"] == "ok" and floor["probe_ticks"] == ticks, floor
    # every tick after the first (unpaced: the schedule starts after it) is started on the schedule
    assert 0 < data["realtime"]["start_lateness_s"]["n"] < data["realtime"]["ticks"]
    _assert_finite(data, FOOTPRINT_KEYS)
    rss = data["footprint"]["peak_rss_bytes"]
    for node in ("plant", "recorder"):
        assert node in rss, (node, rss, problems)
    nodes = {name: b for name, b in rss.items() if name != "bringup"}
    assert len(nodes) >= len(GRAPH_NODES), rss
    assert all(math.isfinite(b) and b > 0 for b in rss.values()), rss
    _assert_table(data)


@pytest.mark.ros
@pytest.mark.parametrize("typed", [False, True])
def test_the_two_floors_publish_and_take_what_they_say(ros, cfg, typed):
    """The empty pipeline's stages take serialized CDR (the strict floor) or rclpy message objects
    (the message-object floor), and a tick round-trips through either."""
    from std_msgs.msg import Float64MultiArray               # rclpy: only the ROS tests load it
    from benchmarks.empty_pipeline import EmptyPipeline
    pipe = EmptyPipeline(5, ("computed_torque",), 10.0, cfg["simulation"]["dt"], typed=typed)
    node = pipe.nodes[0]
    try:
        subs = [s for s in node.node.subscriptions if s.topic_name == "/control/command_accel"]
        assert len(subs) == 1 and subs[0].raw is (not typed)
        _, kind, template = node.pubs["/control/torques"]
        assert isinstance(template[0], Float64MultiArray) == typed
        msg = node.stamp(kind, template, 7)
        assert node.tick_of(kind, msg, template[1] if not typed else 4) == 7
    finally:
        node.node.destroy_node()


def test_humanoid_gait_bench_runs_the_checkouts_benchmarks(capsys):
    assert cli.main(["bench", "--sections", "nothing"]) == 2          # benchmarks.cli's usage error
    assert "unknown section" in capsys.readouterr().err


def test_humanoid_gait_bench_without_a_checkout_says_so(tmp_path, capsys):
    """An installed package (no benchmarks/ beside it): one line on stderr, exit 2."""
    package = tmp_path / "humanoid_gait"
    package.mkdir()
    shutil.copy(REPO / "humanoid_gait" / "cli.py", package / "cli.py")
    spec = importlib.util.spec_from_file_location("installed_cli", package / "cli.py")
    installed = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(installed)
    assert installed.bench_main(["--quick"]) == 2
    err = capsys.readouterr().err
    assert len(err.strip().splitlines()) == 1 and "source tree" in err, err
