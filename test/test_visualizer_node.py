"""The visualizer node in a composed graph: one MarkerArray and one tracking array per tick, stamped
with the tick's sim time, in the world frame; it never holds up the loop and reports what it drew.
Waits poll against deadlines."""
import json
import os
import random
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.ros

TICKS = 120          # LDS, LSS (tick ~18), RDS (~51), RSS (~74)
DEADLINE = 120.0     # wall s for the whole run (it takes a few)


@pytest.fixture(scope="module")
def run():
    import rclpy
    from std_msgs.msg import Float64MultiArray, String
    from visualization_msgs.msg import MarkerArray

    from humanoid_gait.nodes import contract as c
    from humanoid_gait.nodes.base import make_executor
    from humanoid_gait.nodes.computed_torque import ComputedTorqueNode
    from humanoid_gait.nodes.opc_controller import OpcControllerNode
    from humanoid_gait.nodes.phase_selector import PhaseSelectorNode
    from humanoid_gait.nodes.plant import PlantNode
    from humanoid_gait.nodes.reference_generator import ReferenceGeneratorNode
    from humanoid_gait.nodes.visualizer import VisualizerNode
    from humanoid_gait.topics import VIZ_TRACKING, VIZ_WALKER
    MARKERS_TOPIC, TRACKING_TOPIC = VIZ_WALKER.name, VIZ_TRACKING.name

    saved = os.environ.get("ROS_AUTOMATIC_DISCOVERY_RANGE")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    rclpy.init(domain_id=int(os.environ.get("HG_TEST_DOMAIN_ID", random.randint(161, 200))))
    executor = make_executor()
    got = {"markers": [], "tracking": [], "reports": {}}
    nodes = []
    try:
        probe = rclpy.create_node("probe", start_parameter_services=False, enable_rosout=False)
        probe.create_subscription(MarkerArray, MARKERS_TOPIC, got["markers"].append, c.DATA_QOS)
        probe.create_subscription(Float64MultiArray, TRACKING_TOPIC, got["tracking"].append, c.DATA_QOS)

        def on_report(msg):
            body = json.loads(msg.data)
            got["reports"][body["node"]] = body
        probe.create_subscription(String, c.REPORT, on_report, c.LATCHED_QOS)
        # the thesis preset: its reference holds O1 and G1, whose ghosts and tracking are checked
        # here (the feasible gait's reference holds the whole-body CoM instead)
        common = {"walker_config": str(Path(__file__).resolve().parents[1] / "config" / "thesis.yaml")}
        viz = VisualizerNode(parameters=common)
        nodes = [probe, viz] + [cls(parameters=common) for cls in (
            ComputedTorqueNode, OpcControllerNode, ReferenceGeneratorNode, PhaseSelectorNode)]
        nodes.append(PlantNode(parameters={**common, "max_ticks": TICKS, "cycles": 0}))
        for node in nodes:
            executor.add_node(node)
        deadline = time.monotonic() + DEADLINE
        while "visualizer" not in got["reports"] or len(got["markers"]) < viz.published[MARKERS_TOPIC] \
                or len(got["tracking"]) < viz.published[TRACKING_TOPIC]:
            assert time.monotonic() < deadline, f"run not over: reports {sorted(got['reports'])}"
            executor.spin_once(timeout_sec=0.05)
        yield got, viz
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
        rclpy.try_shutdown()
        if saved is None:
            os.environ.pop("ROS_AUTOMATIC_DISCOVERY_RANGE", None)
        else:
            os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = saved


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def test_one_marker_array_per_tick_in_tick_order(run):
    got, viz = run
    plant = got["reports"]["plant"]
    assert plant["ticks"] == TICKS and not plant["lockstep_errors"]
    report = got["reports"]["visualizer"]
    assert report["published"] == {"/viz/walker": TICKS, "/viz/tracking": TICKS}
    assert report["dropped_ticks"] == 0 and report["missing"] == {} and not report["lockstep_errors"]
    stamps = [stamp_ns(m.markers[0].header) for m in got["markers"]]
    assert stamps == [k * 10_000_000 for k in range(TICKS)]
    for array in got["markers"]:
        assert {m.header.frame_id for m in array.markers} == {"world"}
        assert len({stamp_ns(m.header) for m in array.markers}) == 1


def test_markers_of_a_tick(run):
    from visualization_msgs.msg import Marker
    got, _ = run
    phases = set()
    for array in got["markers"]:
        by = {(m.ns, m.id): m for m in array.markers}
        skeleton = by[("skeleton", 0)]
        assert skeleton.type == Marker.LINE_LIST and len(skeleton.points) == 24 and len(skeleton.colors) == 24
        assert by[("joints", 0)].type == Marker.SPHERE_LIST and len(by[("joints", 0)].points) == 12
        for i in (0, 1):
            foot = by[("feet", i)]
            assert foot.type == Marker.LINE_STRIP and len(foot.points) == 4
            assert foot.points[0] == foot.points[-1]                       # closed triangle
        phase = by[("phase", 0)].text.split()[0]
        phases.add(phase)
        arrows = [by[("ground_force", i)] for i in (0, 1)]
        on_ground = [a for a in arrows if a.action == Marker.ADD]
        assert len(on_ground) == (2 if phase.endswith("DS") else 1), phase
        for arrow in on_ground:
            start, end = arrow.points
            assert abs(start.z) < 1e-6                                      # CoP on the ground
            assert 0.05 < end.z - start.z < 1.5                             # 50 ... 1500 N up
            text = by[("ground_force_text", arrow.id)]
            assert text.type == Marker.TEXT_VIEW_FACING and text.text.endswith(" N")
            force = float(text.text.split()[1])
            length = np.linalg.norm([end.x - start.x, end.y - start.y, end.z - start.z])
            assert force == pytest.approx(1000.0 * length, abs=1.0)        # 1 m per 1000 N
        for i in (0, 1):
            ghost = by[("reference", i)]
            assert ghost.type == Marker.SPHERE and ghost.action == Marker.ADD and ghost.color.a < 1.0
    assert phases == {"LDS", "LSS", "RDS", "RSS"}


def test_swing_heel_path_accumulates_during_a_swing(run):
    from visualization_msgs.msg import Marker
    got, _ = run
    lengths = []
    for array in got["markers"]:
        by = {(m.ns, m.id): m for m in array.markers}
        phase = by[("phase", 0)].text.split()[0]
        path = by[("swing_heel_path", 0)]
        n = len(path.points) if path.action == Marker.ADD else 0
        lengths.append((phase, n))
    lss = [n for phase, n in lengths if phase == "LSS"]
    assert lss and lss == sorted(lss) and lss[-1] == len(lss)              # one point per swing tick
    rss = [n for phase, n in lengths if phase == "RSS"]
    assert rss[0] <= 1 and rss == sorted(rss)                               # a new swing starts afresh


def test_tracking_reference_and_actual(run):
    from humanoid_gait.nodes.codec import decode_array
    got, _ = run
    rows = [decode_array(m) for m in got["tracking"]]
    assert [r[0] for r in rows] == list(range(TICKS))
    assert rows[0][3] == (("reference", "actual"), ("O1", "G1", "heel"), ("x", "y", "z"))
    values = np.array([r[2] for r in rows])                                  # (ticks, 2, 3, 3)
    aligned = np.isfinite(values[:, 0, 0, 0])
    assert aligned[10:].mean() > 0.9                                         # a reference for almost every tick
    error = np.abs(values[aligned, 0, :2] - values[aligned, 1, :2])          # O1, G1
    assert np.nanmax(error) < 0.05                                           # tracked within 5 cm
