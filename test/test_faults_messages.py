"""Bad input messages are rejected, counted and never acted on; a stage that cannot compute its tick
fails cleanly. The codec checks, the lockstep buffer, and nodes fed directly (no spinning, no timing)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.parameter import Parameter
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from humanoid_gait import topics as T
from humanoid_gait.config import ConfigError, load_config
from humanoid_gait.errors import NumericalFailure
from humanoid_gait.gait.reference import SS_LABELS, Reference
from humanoid_gait.model.names import JOINT_NAMES
from humanoid_gait.nodes import codec
from humanoid_gait.nodes import contract as c
from humanoid_gait.nodes.codec import BadMessage
from humanoid_gait.nodes.computed_torque import ComputedTorqueNode
from humanoid_gait.nodes.lockstep import LockstepError, TickInputs
from humanoid_gait.nodes.parameters import check_node_parameter, split_parameters
from humanoid_gait.nodes.plant import WAIT_TORQUES, PlantNode
from humanoid_gait.sim import build_stages

JOINTS = JOINT_NAMES


def vector_msg(tick, values, t=None, labels=JOINTS):
    return codec.ArrayCodec(T.ArrayLayout((tuple(labels),))).encode(tick, tick * 0.01 if t is None else t, values)


def raw_array(data, dims, offset=2):
    """A Float64MultiArray built by hand (whatever a foreign publisher might send)."""
    msg = Float64MultiArray()
    msg.layout.data_offset = offset
    msg.layout.dim = [MultiArrayDimension(label=label, size=size, stride=size) for label, size in dims]
    msg.data = [float(v) for v in data]
    return msg


# --- the codec's checks ------------------------------------------------------------------------------
def test_good_messages_decode():
    tick, t, u = codec.decode_joint_vector(vector_msg(7, np.arange(12.0)))
    assert (tick, t) == (7, 0.07) and np.array_equal(u, np.arange(12.0))
    assert codec.decode_phase(codec.ArrayCodec(T.PHASE_LAYOUT).encode(3, 0.03, [2])) == (3, 0.03, 2)
    points = np.arange(18.0).reshape(6, 3)
    assert np.array_equal(codec.decode_key_points(codec.ArrayCodec(T.KEY_POINTS_LAYOUT).encode(1, 0.01, points))[2], points)
    states = np.arange(36.0).reshape(2, 6, 3)
    assert np.array_equal(codec.decode_key_point_states(codec.ArrayCodec(T.KEY_POINT_STATES_LAYOUT).encode(1, 0.01, states))[2],
                          states)


@pytest.mark.parametrize("msg,fragment", [
    (vector_msg(1, [1.0] * 11, labels=JOINTS[:11]), "layout (11,), expected (12,)"),
    (vector_msg(1, [1.0] * 5 + [math.nan] + [1.0] * 6), "non-finite value(s) at theta7"),
    (vector_msg(1, [1.0] * 11 + [math.inf]), "non-finite value(s) at theta13"),
    (raw_array([1, 0.01] + [0.0] * 11, [(",".join(JOINTS), 12)]), "13 values, expected 14"),
    (raw_array([0.0] * 12, [(",".join(JOINTS), 12)], offset=0), "data_offset 0, expected 2"),
    (raw_array([math.nan, 0.0] + [0.0] * 12, [(",".join(JOINTS), 12)]), "header"),
    (raw_array([1.5, 0.0] + [0.0] * 12, [(",".join(JOINTS), 12)]), "tick 1.5 in the header"),
    (raw_array([-3, 0.0] + [0.0] * 12, [(",".join(JOINTS), 12)]), "tick -3.0 in the header"),
    (raw_array([1, 0.0] + [0.0] * 12, [("a,b,c,d,e,f,g,h,i,j,k,l", 12)]), "dim 0 labelled"),
])
def test_bad_joint_vectors_are_named(msg, fragment):
    with pytest.raises(BadMessage) as err:
        codec.decode_joint_vector(msg)
    assert fragment in str(err.value)


@pytest.mark.parametrize("value,fragment", [(7, "unknown phase 7.0"), (math.nan, "unknown phase nan"),
                                            (1.5, "unknown phase 1.5"), (-1, "unknown phase -1.0")])
def test_unknown_phases_are_rejected(value, fragment):
    with pytest.raises(BadMessage, match=fragment):
        codec.decode_phase(raw_array([4, 0.04, value], [("phase", 1)]))


def test_bad_joint_states_and_references_are_rejected():
    clock = c.TickClock(0.01)
    joints = codec.JointStateCodec(clock)
    msg = joints.encode(2, np.zeros(12), np.zeros(12))
    assert joints.decode(msg)[0] == 2
    msg = joints.encode(2, np.zeros(12), np.r_[np.zeros(11), np.nan])
    with pytest.raises(BadMessage, match="velocity: 1 non-finite value"):
        joints.decode(msg)
    msg = joints.encode(2, np.zeros(11), np.zeros(12))
    with pytest.raises(BadMessage, match="position: 11 values, expected 12"):
        joints.decode(msg)
    msg = joints.encode(2, np.zeros(12), np.zeros(12))
    msg.header.stamp.nanosec += 1
    with pytest.raises(BadMessage, match="not on the 10000000 ns tick grid"):
        joints.decode(msg)

    ref = Reference(phase=1, labels=SS_LABELS, p_des=np.zeros(9), v_des=np.zeros(9), dt=0.02)
    ok = codec.ReferenceCodec().encode(5, 0.05, ref)
    assert codec.ReferenceCodec.decode(ok)[2].labels == tuple(SS_LABELS)
    bad = codec.ReferenceCodec().encode(5, 0.05, Reference(1, SS_LABELS, np.r_[np.zeros(8), np.nan], np.zeros(9), 0.02))
    with pytest.raises(BadMessage, match="non-finite"):
        codec.ReferenceCodec.decode(bad)
    bad = codec.ReferenceCodec().encode(5, 0.05, Reference(1, SS_LABELS, np.zeros(9), np.zeros(9), 0.0))
    with pytest.raises(BadMessage, match="prediction range dt = 0.0"):
        codec.ReferenceCodec.decode(bad)
    bad = codec.ReferenceCodec().encode(5, 0.05, Reference(9, SS_LABELS, np.zeros(9), np.zeros(9), 0.02))
    with pytest.raises(BadMessage, match="unknown phase 9"):
        codec.ReferenceCodec.decode(bad)


def test_lockstep_buffer_rejects_duplicate_stale_and_out_of_order_ticks():
    inputs = TickInputs(["a", "b"])
    assert inputs.put(0, "a", 1) is None
    with pytest.raises(LockstepError, match="received twice"):
        inputs.put(0, "a", 1)
    with pytest.raises(LockstepError, match="tick 2 arrived while tick 0 is being collected"):
        inputs.put(2, "b", 1)
    assert inputs.put(0, "b", 2) == {"a": 1, "b": 2}
    with pytest.raises(LockstepError, match="tick 0 arrived after tick 0 was used"):
        inputs.put(0, "b", 2)
    assert inputs.next_tick == 1


def test_node_parameters_are_checked():
    assert check_node_parameter("tick_timeout", 3) == 3.0
    assert check_node_parameter("cycles", 2.0) == 2
    for key, value, fragment in [("cycles", -1, "cycles = -1: expected a whole number >= 0"),
                                 ("cycles", 2.5, "expected a whole number"),
                                 ("tick_timeout", 0, "tick_timeout = 0: expected a number > 0"),
                                 ("real_time", "yes", "expected true or false"),
                                 ("drain_timeout", math.inf, "expected a finite number"),
                                 ("bag_path", 3, "expected a string")]:
        with pytest.raises(ConfigError) as err:
            check_node_parameter(key, value)
        assert fragment in str(err.value)
    node, core = split_parameters({"cycles": 1, "walker.mass": 60.0, "use_sim_time": True})
    assert node == {"cycles": 1, "use_sim_time": True} and core == {"walker.mass": 60.0}
    with pytest.raises(ConfigError, match="tick_timout = 2: unknown parameter .did you mean tick_timeout"):
        split_parameters({"tick_timout": 2})


# --- nodes fed directly ------------------------------------------------------------------------------
# (the `ros` fixture, rclpy initialised in a private domain, is in conftest.py)


def test_node_parameters_are_declared_with_their_rules(ros):
    """rclpy holds the rules too: type, range and read-only in each parameter's descriptor; an int given
    for a float parameter arrives as a float; use_sim_time keeps the node's default unless given."""
    node = ComputedTorqueNode(parameters={"tick_timeout": 3})
    try:
        assert node.get_parameter("tick_timeout").value == 3.0
        described = node.describe_parameter("tick_timeout")
        assert described.read_only and described.additional_constraints == "a number > 0"
        assert 0 < described.floating_point_range[0].from_value < 1e-300
        assert node.describe_parameter("cycles").integer_range[0].from_value == 0
        assert not node.set_parameters([Parameter("cycles", value=3)])[0].successful
        assert node.get_parameter("use_sim_time").value is True
    finally:
        node.destroy_node()


def feed(node, topic: str):
    """The node's (guarded) subscription callback of `topic`, fed as the run's publisher sends a
    message: serialized and signed with the run key."""
    from rclpy.serialization import serialize_message

    from humanoid_gait.nodes import auth
    callback = next(s.callback for s in node.subscriptions if s.topic_name == topic)
    signer = auth.DataSigner(node.run_key, topic)

    def send(msg) -> None:
        callback(signer.sign(bytes(msg) if isinstance(msg, (bytes, bytearray)) else serialize_message(msg)))
    return send


@pytest.mark.ros
def test_the_plant_rejects_bad_torques_and_keeps_waiting_for_a_valid_one(ros):
    plant = PlantNode(parameters={"cycles": 0})
    try:
        plant.started = True
        plant._start_tick()
        on_phase, on_torques = feed(plant, "/gait/phase"), feed(plant, "/control/torques")
        on_phase(raw_array([0, 0.0, 7], [("phase", 1)]))              # unknown phase
        on_phase(codec.ArrayCodec(T.PHASE_LAYOUT).encode(3, 0.03, [0]))           # not this tick
        on_phase(codec.ArrayCodec(T.PHASE_LAYOUT).encode(0, 0.0, [0]))            # the real one
        assert plant.state == WAIT_TORQUES
        q = plant.plant.q.copy()
        on_torques(vector_msg(0, [0.0] * 5 + [math.nan] + [0.0] * 6))
        on_torques(vector_msg(0, [0.0] * 11, labels=JOINTS[:11]))
        on_torques(vector_msg(1, np.zeros(12)))                      # the next tick: out of order
        on_torques(vector_msg(0, [1e300] * 11 + [math.inf]))
        assert plant.plant.tick == 0 and plant.state == WAIT_TORQUES   # nothing integrated
        np.testing.assert_array_equal(plant.plant.q, q)
        assert plant.published["/plant/applied_effort"] == 0
        assert plant.rejected == {"/gait/phase": 2, "/control/torques": 4}
        assert any("non-finite value(s) at theta7" in r for r in plant.rejections)
        on_torques(vector_msg(0, np.zeros(12)))                      # a valid one
        assert plant.plant.tick == 0 and plant.missing_inputs() == ["/control/command_check"]
        on_check = feed(plant, "/control/command_check")
        on_check(codec.ArrayCodec(T.COMMAND_CHECK.layout).encode(0, 0.0, np.zeros(12), [0.0]))
        assert plant.plant.tick == 1 and plant.published["/plant/applied_effort"] == 1   # the tick went on
        on_torques(vector_msg(0, np.zeros(12)))                      # a duplicate of tick 0
        assert plant.rejected["/control/torques"] == 5 and plant.plant.tick == 1
        report = plant.report()
        assert report["rejected"] == {"/gait/phase": 2, "/control/torques": 5}
        assert len(report["lockstep_errors"]) == 3 and report["failure"] == ""
    finally:
        plant.destroy_node()


def stage_inputs(tick=0):
    plant = build_stages(load_config()).plant
    joints = codec.JointStateCodec(c.TickClock(0.01)).encode(tick, plant.q, plant.qd)
    return codec.ArrayCodec(T.PHASE_LAYOUT).encode(tick, tick * 0.01, [0]), joints


@pytest.mark.ros
def test_a_stage_never_passes_a_rejected_message_on(ros):
    node = ComputedTorqueNode(parameters={})
    try:
        faults = []
        node.publish_fault = lambda kind, **body: faults.append((kind, body))
        phase, joints = stage_inputs()
        on_phase, on_joints, on_accel = (feed(node, t) for t in ("/gait/phase", "/joint_states",
                                                                  "/control/command_accel"))
        on_phase(phase)
        on_joints(joints)
        on_accel(vector_msg(0, [math.nan] * 12))
        on_accel(vector_msg(4, np.zeros(12)))
        assert node.published["/control/torques"] == 0
        assert node.rejected == {"/control/command_accel": 2}
        on_accel(vector_msg(0, np.zeros(12)))
        assert node.published["/control/torques"] == 1 and node.inputs.next_tick == 1
        on_phase(phase)                                   # tick 0 again
        assert node.rejected == {"/control/command_accel": 2, "/gait/phase": 1}
        assert not faults and not node.failure
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_stage_acts_on_no_input_after_its_report(ros):
    """An abort cuts a tick short: the stage reports at once, and an input of that tick still in flight
    must not make it publish beyond its reported counts (the bag would hold one message more)."""
    node = ComputedTorqueNode(parameters={})
    try:
        phase, joints = stage_inputs()
        on_phase, on_joints, on_accel = (feed(node, t) for t in ("/gait/phase", "/joint_states",
                                                                  "/control/command_accel"))
        on_phase(phase)
        on_joints(joints)
        node.on_abort({"reason": "a test", "abort": True})
        assert node.reported
        on_accel(vector_msg(0, np.zeros(12)))            # the last input of tick 0, after the report
        assert node.published["/control/torques"] == 0 and node.inputs.next_tick == 0
        assert node.rejected == {} and node.accepted["/control/command_accel"] == 0
    finally:
        node.destroy_node()


@pytest.mark.ros
def test_a_stage_that_cannot_compute_its_tick_fails_cleanly(ros):
    node = ComputedTorqueNode(parameters={})
    try:
        faults = []
        node.publish_fault = lambda kind, **body: faults.append((kind, body))
        phase, joints = stage_inputs()

        def singular(*_):
            raise NumericalFailure("singular Newton-Euler system", 0, "LDS")
        node.torque.compute = singular
        for topic, msg in (("/gait/phase", phase), ("/joint_states", joints),
                           ("/control/command_accel", vector_msg(0, np.zeros(12)))):
            feed(node, topic)(msg)
        assert node.published["/control/torques"] == 0
        assert node.failure == "numerical failure: tick 0, LDS: singular Newton-Euler system"
        assert faults == [("failed", {"message": node.failure})]
        assert node.report()["failure"] == node.failure
    finally:
        node.destroy_node()

    node = ComputedTorqueNode(parameters={})
    try:
        node.publish_fault = lambda kind, **body: None
        node.torque.compute = lambda *_: np.full(12, np.nan)          # a NaN output is never published
        for topic, msg in (("/gait/phase", phase), ("/joint_states", joints),
                           ("/control/command_accel", vector_msg(0, np.zeros(12)))):
            feed(node, topic)(msg)
        assert node.published["/control/torques"] == 0
        assert "computed a non-finite /control/torques" in node.failure
    finally:
        node.destroy_node()
