"""The topics of the node graph, one row each: name, message type, publisher, subscribers, array
layout, NaN policy, QoS and what it carries. This is the only place a topic's name is written; the
nodes' publishers and subscriptions (humanoid_gait.nodes.contract), the codecs' layouts
(humanoid_gait.nodes.codec), the recorder, the bag's rows (humanoid_gait.bag.rows) and docs/topics.md
(`python -m humanoid_gait.topics > docs/topics.md`) are derived from it. Adding a topic is adding a
row here (and the code that publishes or reads it).

The table is plain data without ROS, so the bag layer reads it; the node layer turns the type names
and QoS into rclpy's classes and profiles.

Stamps. Tick k has sim time t_k = k * tick_period. Stamped messages (JointState, WrenchStamped,
Clock) carry t_k in header.stamp. A std_msgs/Float64MultiArray has no header, so every array of the
graph carries (tick, t) in its leading padding: layout.data_offset = HEADER_LEN (+ extra header
values), data[0] = tick (an integer as float64), data[1] = the plant's t (s, float64, bit-exact),
then the payload.

Layout labels. Each dimension's label lists the labels of its indices, comma-separated, e.g. a
12-vector has one dim labelled "theta2,theta3,...,theta13"; key points have dim[0]
"O1,G1,A10,A11,O12,O13" and dim[1] "x,y,z" (row-major, stride as in MultiArrayLayout).
"""
from __future__ import annotations

import importlib
import sys
from dataclasses import dataclass

from .dynamics.contact import FIELDS as CONTACT_FIELDS
from .dynamics.plant import REACTION_JOINTS
from .gait.reference import DS_LABELS, SS_LABELS
from .gait.zmp_reference import DS_LABELS as PREVIEW_DS_LABELS
from .gait.zmp_reference import SS_LABELS as PREVIEW_SS_LABELS
from .model.names import JOINT_NAMES, KEY_POINTS
from .viz.scene import TRACKED

# --- node names (also the executables and the keys of the ready/report handshake) -------------------
PLANT = "plant"
SELECTOR = "phase_selector"
REFERENCE = "reference_generator"
CONTROLLER = "opc_controller"     # whatever control law it runs (humanoid_gait.nodes.controller)
TORQUE = "computed_torque"
RECORDER = "recorder"
VISUALIZER = "visualizer"         # not a stage: subscribes, draws, never holds up the loop
STAGE_NODES = (PLANT, SELECTOR, REFERENCE, CONTROLLER, TORQUE)
BRINGUP = "bringup"               # the supervisor of a run (humanoid_gait.bringup)
REPLAY = "replay"                 # republishes a bag (humanoid_gait.replay)
LIVE = "foxglove_live"            # forwards a run to Foxglove (humanoid_gait.live.live_node)
EVERY_NODE = "every node"

# --- message types ('pkg/msg/Type') -----------------------------------------------------------------
ARRAY = "std_msgs/msg/Float64MultiArray"
JOINT_STATE = "sensor_msgs/msg/JointState"
WRENCH = "geometry_msgs/msg/WrenchStamped"
CLOCK_TYPE = "rosgraph_msgs/msg/Clock"
MARKER_ARRAY = "visualization_msgs/msg/MarkerArray"
STRING = "std_msgs/msg/String"
# how each type goes on the wire (the encoders of humanoid_gait.nodes.codec / humanoid_gait.bag.cdr)
CODECS = {
    ARRAY: "ArrayCodec (prefix + float64)",
    JOINT_STATE: "JointStateCodec",
    WRENCH: "WrenchLayout",
    CLOCK_TYPE: "clock_cdr",
    MARKER_ARRAY: "rclpy",
    STRING: "rclpy (JSON)",
}


# --- QoS ------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Qos:
    """A QoS profile (keep last `depth`, reliable); humanoid_gait.nodes.contract makes rclpy's of it."""
    depth: int
    latched: bool          # transient local: a late joiner gets the last messages

    def __str__(self) -> str:
        return f"reliable, {'transient local' if self.latched else 'volatile'}, depth {self.depth}"


# Data links: reliable and volatile. Lockstep keeps at most one message per topic in flight to a stage,
# so depth 1 would do for the stages; the depth is sized for the slowest reader (the recorder), whose
# unacknowledged samples the writer must hold: 1000 samples = 10 s of sim time of lag.
DATA_LINK = Qos(depth=1000, latched=False)
# Handshake: latched, so a late joiner still sees every node's last ready/report message.
HANDSHAKE = Qos(depth=10, latched=True)
# Requests to the graph (switch_controller): latched, deep enough for a whole switch schedule.
CONTROL_REQUEST = Qos(depth=100, latched=True)


# --- array layouts ----------------------------------------------------------------------------------
HEADER_LEN = 2                 # (tick, t) in the padding of every Float64MultiArray
XYZ = ("x", "y", "z")
FEET = ("left", "right")


@dataclass(frozen=True, eq=False)
class ArrayLayout:
    """The shape of a Float64MultiArray: the labels of each dimension (row-major), and how many header
    values follow (tick, t) in its padding (e.g. the reference's phase, dt). Compared and hashed by
    identity: each layout is one object of the table, and the codecs look their decoders up by it
    once per message."""
    dims: tuple[tuple[str, ...], ...]
    extra_header: int = 0

    @property
    def header_len(self) -> int:
        return HEADER_LEN + self.extra_header

    @property
    def shape(self) -> tuple[int, ...]:
        return tuple(len(labels) for labels in self.dims)

    def __str__(self) -> str:
        dims = " x ".join(",".join(labels) for labels in self.dims)
        return dims + (f"; header +{self.extra_header}" if self.extra_header else "")


PHASE_LAYOUT = ArrayLayout((("phase",),))
KEY_POINTS_LAYOUT = ArrayLayout((KEY_POINTS, XYZ))
KEY_POINT_STATES_LAYOUT = ArrayLayout((("position", "velocity"), KEY_POINTS, XYZ))
JOINT_VECTOR_LAYOUT = ArrayLayout((JOINT_NAMES,))
REFERENCE_SS_LAYOUT = ArrayLayout((("p_des", "v_des"), tuple(SS_LABELS)), extra_header=2)   # + phase, dt
REFERENCE_DS_LAYOUT = ArrayLayout((("p_des", "v_des"), tuple(DS_LABELS)), extra_header=2)
# the feasible gait's references (gait/zmp_reference.py): whole-body CoM, pelvis height, trunk, swing foot
REFERENCE_SS_PREVIEW_LAYOUT = ArrayLayout((("p_des", "v_des"), tuple(PREVIEW_SS_LABELS)), extra_header=2)
REFERENCE_DS_PREVIEW_LAYOUT = ArrayLayout((("p_des", "v_des"), tuple(PREVIEW_DS_LABELS)), extra_header=2)
LOOP_ERROR_LAYOUT = ArrayLayout((("loop_error",),))
ACTIVE_LAW_LAYOUT = ArrayLayout((("law",),))
COMMAND_CHECK_LAYOUT = ArrayLayout((JOINT_NAMES,), extra_header=1)           # + 1 acceleration / 0 effort
CONTRACT_LAYOUT = ArrayLayout((("accel_residual", "loop_violation"),))
COP_LAYOUT = ArrayLayout((FEET, XYZ))
CONTACT_LAYOUT = ArrayLayout((FEET, CONTACT_FIELDS))
JOINT_POINTS_LAYOUT = ArrayLayout((REACTION_JOINTS, XYZ))
TRACKING_LAYOUT = ArrayLayout((("reference", "actual"), TRACKED, XYZ))


# --- the table --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Topic:
    name: str
    type_name: str                    # 'pkg/msg/Type'
    publisher: str
    subscribers: tuple[str, ...]      # stage nodes that consume it (the recorder takes every data topic)
    description: str
    layouts: tuple[ArrayLayout, ...] = ()   # a Float64MultiArray's layouts (none: set by the publisher)
    nan_allowed: bool = False         # NaN is a value here (else a stage never publishes a non-finite value)
    observers: tuple[str, ...] = ()   # nodes outside the loop that read it (the visualizer)
    frame_id: str = ""                # of a stamped message
    qos: Qos = DATA_LINK
    signed: bool = True               # carries the run's MAC trailer (humanoid_gait.nodes.auth)

    @property
    def in_loop(self) -> bool:
        """A lockstep link: some stage waits for it, so both ends must match before tick 0."""
        return bool(self.subscribers)

    @property
    def layout(self) -> ArrayLayout:
        """The one layout of an array topic."""
        if len(self.layouts) != 1:
            raise ValueError(f"{self.name} has {len(self.layouts)} layouts")
        return self.layouts[0]

    @property
    def msg_type(self) -> type:
        """The rclpy message class. Imported when asked for, so this table stays ROS-free for the
        bag layer; only the node layer asks."""
        package, _, name = self.type_name.split("/")
        return getattr(importlib.import_module(f"{package}.msg"), name)

    @property
    def codec(self) -> str:
        return CODECS[self.type_name]


def _array(name, publisher, subscribers, description, *layouts, **more) -> Topic:
    return Topic(name, ARRAY, publisher, subscribers, description, layouts=layouts, **more)


# a bounded type: Fast DDS refuses a payload longer than its 12 bytes, so it carries no MAC trailer
CLOCK = Topic("/clock", CLOCK_TYPE, PLANT, (), "sim time t_k, published as tick k starts", signed=False)
PRE_SWITCH_PHASE = _array("/plant/pre_switch/phase", PLANT, (SELECTOR,),
                          "plant's phase model at the start of tick k", PHASE_LAYOUT)
PRE_SWITCH_KEY_POINTS = _array("/plant/pre_switch/key_points", PLANT, (SELECTOR,),
                               "key points of tick k before the switch, m", KEY_POINTS_LAYOUT)
GAIT_PHASE = _array("/gait/phase", SELECTOR, (PLANT, REFERENCE, CONTROLLER, TORQUE), "phase id of tick k",
                    PHASE_LAYOUT, observers=(VISUALIZER,))
JOINT_STATES = Topic("/joint_states", JOINT_STATE, PLANT, (CONTROLLER, TORQUE),
                     "q (rad), qd (rad/s) of tick k after the switch", observers=(VISUALIZER,))
KEY_POINT_STATES = _array("/plant/key_points", PLANT, (REFERENCE, CONTROLLER),
                          "key points (m) and their velocities (m/s) of tick k after the switch",
                          KEY_POINT_STATES_LAYOUT, observers=(VISUALIZER,))
GAIT_REFERENCE = _array("/gait/reference", REFERENCE, (CONTROLLER,),
                        "p_des, v_des for t_k + dt; header (tick, t, phase, dt); SS or DS labels",
                        REFERENCE_SS_LAYOUT, REFERENCE_DS_LAYOUT, REFERENCE_SS_PREVIEW_LAYOUT,
                        REFERENCE_DS_PREVIEW_LAYOUT, observers=(VISUALIZER,))
COMMAND_ACCEL = _array("/control/command_accel", CONTROLLER, (TORQUE,), "command accelerations u, rad/s^2",
                       JOINT_VECTOR_LAYOUT)
ACTIVE_LAW = _array("/control/active_law", CONTROLLER, (),
                    "index of the control law that computed tick k in the run's law list (the controller's "
                    "report: laws; runner/switching.py)", ACTIVE_LAW_LAYOUT)
COMMAND_EFFORT = _array("/control/command_effort", CONTROLLER, (TORQUE,),
                        "an effort-level law's command: joint torques T of tick k, N m (the computed-torque node "
                        "passes them on; an acceleration-level law publishes /control/command_accel instead)",
                        JOINT_VECTOR_LAYOUT)
TORQUES = _array("/control/torques", TORQUE, (PLANT,), "joint torques T of tick k, N m", JOINT_VECTOR_LAYOUT)
COMMAND_CHECK = _array("/control/command_check", TORQUE, (PLANT,),
                       "the command u the torques of tick k realise, rad/s^2, for the plant's contract monitor; "
                       "header +1: 1 = acceleration-level (u), 0 = effort-level (u zero: the torques are the command)",
                       COMMAND_CHECK_LAYOUT)
APPLIED_EFFORT = Topic("/plant/applied_effort", JOINT_STATE, PLANT, (),
                       "torques applied over [t_k, t_k+1] (effort, N m)")
JOINT_ACCEL = _array("/plant/joint_accel", PLANT, (), "qdd of tick k, rad/s^2", JOINT_VECTOR_LAYOUT)
REACTIONS = _array("/plant/reactions", PLANT, (),
                   "full reaction vector of tick k (labels: the plant's reaction layout, model-dependent)")
PLANT_CONTRACT = _array("/plant/contract", PLANT, (),
                        "contract monitor of tick k (control/contract.py): max |qdd - u| rad/s^2 and max "
                        "|Phi u + gamma| of the command (0 in single support); NaN for an effort-level law",
                        CONTRACT_LAYOUT, nan_allowed=True)
LOOP_ERROR = _array("/plant/loop_error", PLANT, (), "loop-closure error of tick k, m (0 in single support)",
                    LOOP_ERROR_LAYOUT)
GROUND_WRENCH = {foot: Topic(f"/plant/ground_wrench/{foot}", WRENCH, PLANT, (),
                             f"{foot} ground reaction about its CoP (in contact only)",
                             observers=(VISUALIZER,), frame_id=f"{foot}_foot_cop")
                 for foot in FEET}
GROUND_COP = _array("/plant/ground_cop", PLANT, (), "CoP of each foot, world frame, m; NaN when not in contact",
                    COP_LAYOUT, nan_allowed=True, observers=(VISUALIZER,))
CONTACT = _array("/plant/contact", PLANT, (),
                 "contact conditions of each foot (dynamics/contact.py): normal force N, CoP m, CoP margin m "
                 "(negative outside), friction and yaw demand (<= 1 feasible), violation code, support "
                 "rectangle (centre m, heading rad, half sizes m); NaN when not in contact",
                 CONTACT_LAYOUT, nan_allowed=True, observers=(VISUALIZER,))
# The joint wrenches: frame_id is the joint's name, a frame at the joint point (its row of
# /plant/joint_points) with the world's axes.
JOINT_WRENCH = {joint: Topic(f"/plant/joint_wrench/{joint}", WRENCH, PLANT, (),
                             f"{joint}: wrench of the proximal body on the distal one, world axes, full moment "
                             f"about the joint point; frame_id '{joint}' (at /plant/joint_points, world-aligned); "
                             + ("double support with this toe welded only" if joint.endswith("_toe")
                                else "every tick"), frame_id=joint)
                for joint in REACTION_JOINTS}
JOINT_POINTS = _array("/plant/joint_points", PLANT, (),
                      "joint points (world, m) of the joint wrenches; dims joints x xyz, NaN for a joint not "
                      "in the phase", JOINT_POINTS_LAYOUT, nan_allowed=True)

# the graph's own data topics, in the plant's order of publication
TOPICS: tuple[Topic, ...] = (
    CLOCK, PRE_SWITCH_PHASE, PRE_SWITCH_KEY_POINTS, GAIT_PHASE, JOINT_STATES, KEY_POINT_STATES, GAIT_REFERENCE,
    COMMAND_ACCEL, COMMAND_EFFORT, ACTIVE_LAW, TORQUES, COMMAND_CHECK, APPLIED_EFFORT, JOINT_ACCEL, REACTIONS,
    LOOP_ERROR, PLANT_CONTRACT, *GROUND_WRENCH.values(),
    GROUND_COP, *JOINT_WRENCH.values(), JOINT_POINTS, CONTACT,
)

# the visualizer's outputs (humanoid_gait.nodes.visualizer): recorded when it runs (recorder record_viz)
VIZ_WALKER = Topic("/viz/walker", MARKER_ARRAY, VISUALIZER, (),
                   "skeleton, feet, ground forces, references, swing-heel path of tick k", frame_id="world")
VIZ_TRACKING = _array("/viz/tracking", VISUALIZER, (),
                      "O1, G1, heel: reference and actual at t_k, m; NaN where there is no reference for t_k",
                      TRACKING_LAYOUT, nan_allowed=True)
VIZ_TOPICS: tuple[Topic, ...] = (VIZ_WALKER, VIZ_TRACKING)

# the handshake (std_msgs/String, JSON), latched; not recorded
READY = Topic("/humanoid_gait/ready", STRING, EVERY_NODE, (),
              '{"node": name}, once all of the node\'s links are matched', observers=(BRINGUP, PLANT),
              qos=HANDSHAKE)
REPORT = Topic("/humanoid_gait/report", STRING, EVERY_NODE, (),
               '{"node": name, "published": {topic: n}, ...} when the run ends', observers=(EVERY_NODE,),
               qos=HANDSHAKE)
STOP = Topic("/humanoid_gait/stop", STRING, BRINGUP, (),
             '{"reason": ...}: the plant stops at the next tick boundary (with "abort": every node at once)',
             observers=(EVERY_NODE,), qos=HANDSHAKE)
STATUS = Topic("/humanoid_gait/status", STRING, PLANT, (),
               '{"tick", "t", "phase", "cycles"} every status_every ticks', observers=(BRINGUP,), qos=HANDSHAKE)
FAULT = Topic("/humanoid_gait/fault", STRING, EVERY_NODE, (),
              "a node's fault (stalled, rejected input, numerical failure)", observers=(BRINGUP,), qos=HANDSHAKE)
SWITCH_CONTROLLER = Topic("/humanoid_gait/switch_controller", STRING, BRINGUP, (),
                          '{"tick": k, "controller": spec}: that law computes tick k on (no tick: the next '
                          'tick boundary); from bringup --switch or any tool', observers=(CONTROLLER,),
                          qos=CONTROL_REQUEST)
HANDSHAKE_TOPICS: tuple[Topic, ...] = (READY, REPORT, STOP, STATUS, FAULT, SWITCH_CONTROLLER)

TOPIC = {t.name: t for t in TOPICS + VIZ_TOPICS + HANDSHAKE_TOPICS}
NAN_ALLOWED = frozenset(t.name for t in TOPIC.values() if t.nan_allowed)


def inputs_of(node: str) -> tuple[Topic, ...]:
    """The lockstep inputs of a stage node."""
    return tuple(t for t in TOPICS if node in t.subscribers)


def outputs_of(node: str) -> tuple[Topic, ...]:
    return tuple(t for t in TOPICS + VIZ_TOPICS if t.publisher == node)


def observed_by(node: str) -> tuple[Topic, ...]:
    """What a node outside the loop reads (the visualizer)."""
    return tuple(t for t in TOPICS if node in t.observers)


# --- docs/topics.md -----------------------------------------------------------------------------------
def _cell(text) -> str:
    return str(text).replace("|", "\\|")


def _rows(topics) -> list[str]:
    lines = ["| topic | type | publisher | subscribers | layout | NaN | codec | QoS | description |",
             "| --- | --- | --- | --- | --- | --- | --- | --- | --- |"]
    for t in topics:
        if t.frame_id:
            layout = f"frame `{t.frame_id}`"
        elif t.type_name == ARRAY:
            layout = "<br>".join(f"`{layout}`" for layout in t.layouts) or "labels from the publisher"
        else:
            layout = "—"
        readers = ", ".join(t.subscribers + tuple(f"{o} (observer)" for o in t.observers)) or "—"
        lines.append("| " + " | ".join(_cell(x) for x in (
            f"`{t.name}`", t.type_name.replace("/msg/", "/"), t.publisher, readers, layout,
            "allowed" if t.nan_allowed else "never", t.codec, t.qos, t.description)) + " |")
    return lines


def markdown() -> str:
    """docs/topics.md: the table as Markdown (test_topics holds the committed file to it)."""
    return "\n".join([
        "# Topics",
        "",
        "Generated from `humanoid_gait/topics.py` (`python -m humanoid_gait.topics > docs/topics.md`); edit",
        "the table there, not this file. The recorder records every data topic (and, with `record_viz`, the",
        "visualizer's); subscribers are the stages that wait for a topic in lockstep, observers read it outside",
        "the loop. Every array carries `(tick, t)` in its leading padding (`data_offset` = "
        f"{HEADER_LEN} + extra header values); a layout lists the labels of each dimension. Every data",
        "message but `/clock` ends with the run's 36-byte MAC trailer after its CDR (other readers ignore it;",
        "the bag holds the messages without it) and every handshake message carries `seq` and `mac`: see",
        "docs/security.md.",
        "",
        "## Data topics",
        "",
        *_rows(TOPICS),
        "",
        "## Visualizer",
        "",
        *_rows(VIZ_TOPICS),
        "",
        "## Handshake (not recorded)",
        "",
        *_rows(HANDSHAKE_TOPICS),
        "",
    ])


if __name__ == "__main__":
    sys.stdout.write(markdown())
