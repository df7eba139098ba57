"""The topic contract of the node graph: names, types, who publishes and who subscribes, QoS, and the
conversion between core arrays and messages. Every node and the recorder take their wiring from here.

Stamps. Tick k has sim time t_k = k * tick_period (100 Hz). Stamped messages (JointState, WrenchStamped,
Clock) carry t_k in header.stamp. A std_msgs/Float64MultiArray has no header, so every array of the
graph carries `HEADER = (tick, t)` in its leading padding: layout.data_offset = 2, data[0] = tick
(an integer as float64), data[1] = the plant's t (s, float64, bit-exact), data[2:] = payload.

Layout labels. Each dimension's label lists the labels of its indices, comma-separated, e.g. a
12-vector has one dim labelled "theta2,theta3,...,theta13"; key points have dim[0]
"O1,G1,A10,A11,O12,O13" and dim[1] "x,y,z" (row-major, stride as in MultiArrayLayout); the plant's
post-switch key points add a leading dim "position,velocity".
"""
from __future__ import annotations

import array
from dataclasses import dataclass
from typing import Sequence

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension, String
from visualization_msgs.msg import MarkerArray

from ..bag import cdr

HEADER_LEN = 2                 # (tick, t) in the padding of every Float64MultiArray
NS_PER_S = 1_000_000_000

# Node names (also the executables and the keys of the ready/report handshake).
PLANT = "plant"
SELECTOR = "phase_selector"
REFERENCE = "reference_generator"
CONTROLLER = "opc_controller"
TORQUE = "computed_torque"
RECORDER = "recorder"
VISUALIZER = "visualizer"     # not a stage: subscribes, draws, never holds up the loop
STAGE_NODES = (PLANT, SELECTOR, REFERENCE, CONTROLLER, TORQUE)
# The controller node (humanoid_gait.nodes.controller) keeps the ROS name "opc_controller" whatever
# control law it runs (registry spec in its `controller` parameter or simulation.controller).


@dataclass(frozen=True)
class Topic:
    name: str
    msg_type: type
    publisher: str
    subscribers: tuple[str, ...]      # stage nodes that consume it (the recorder takes every data topic)
    description: str

    @property
    def in_loop(self) -> bool:
        """A lockstep link: some stage waits for it, so both ends must match before tick 0."""
        return bool(self.subscribers)


F64 = Float64MultiArray
TOPICS: tuple[Topic, ...] = (
    Topic("/clock", Clock, PLANT, (), "sim time t_k, published as tick k starts"),
    Topic("/plant/pre_switch/phase", F64, PLANT, (SELECTOR,), "plant's phase model at the start of tick k"),
    Topic("/plant/pre_switch/key_points", F64, PLANT, (SELECTOR,), "key points of tick k before the switch, m"),
    Topic("/gait/phase", F64, SELECTOR, (PLANT, REFERENCE, CONTROLLER, TORQUE), "phase id of tick k"),
    Topic("/joint_states", JointState, PLANT, (CONTROLLER, TORQUE), "q (rad), qd (rad/s) of tick k after the switch"),
    Topic("/plant/key_points", F64, PLANT, (REFERENCE, CONTROLLER), "key points (m) and their velocities (m/s) of tick k after the switch"),
    Topic("/gait/reference", F64, REFERENCE, (CONTROLLER,), "p_des, v_des for t_k + dt; header (tick, t, phase, dt)"),
    Topic("/control/command_accel", F64, CONTROLLER, (TORQUE,), "command accelerations u, rad/s^2"),
    Topic("/control/torques", F64, TORQUE, (PLANT,), "joint torques T of tick k, N m"),
    Topic("/plant/applied_effort", JointState, PLANT, (), "torques applied over [t_k, t_k+1] (effort, N m)"),
    Topic("/plant/joint_accel", F64, PLANT, (), "qdd of tick k, rad/s^2"),
    Topic("/plant/reactions", F64, PLANT, (), "full reaction vector of tick k (labels from the core)"),
    Topic("/plant/loop_error", F64, PLANT, (), "loop-closure error of tick k, m (0 in single support)"),
    Topic("/plant/ground_wrench/left", WrenchStamped, PLANT, (), "left ground reaction about its CoP (in contact only)"),
    Topic("/plant/ground_wrench/right", WrenchStamped, PLANT, (), "right ground reaction about its CoP (in contact only)"),
    Topic("/plant/ground_cop", F64, PLANT, (), "CoP of each foot, world frame, m; NaN when not in contact"),
) + tuple(
    Topic(f"/plant/joint_wrench/{joint}", WrenchStamped, PLANT, (),
          f"{joint}: wrench of the proximal body on the distal one, world axes, full moment about the joint "
          f"point; frame_id '{joint}' (at /plant/joint_points, world-aligned); "
          + ("double support with this toe welded only" if joint.endswith("_toe") else "every tick"))
    for joint in ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
                  "left_toe", "right_toe")
) + (
    Topic("/plant/joint_points", F64, PLANT, (), "joint points (world, m) of the joint wrenches; "
          "dims joints x xyz, NaN for a joint not in the phase"),
)
# The joints of /plant/joint_wrench/<joint> and /plant/joint_points (humanoid_gait.dynamics.plant's
# REACTION_JOINTS), and the frame_id convention of the joint wrenches: the joint's name, a frame at the
# joint point (row of /plant/joint_points) with the world's axes.
WRENCH_JOINTS = ("left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle",
                 "left_toe", "right_toe")
# The visualizer's outputs (humanoid_gait.nodes.visualizer): recorded when it runs (recorder record_viz).
VIZ_TOPICS: tuple[Topic, ...] = (
    Topic("/viz/walker", MarkerArray, VISUALIZER, (), "skeleton, feet, ground forces, references, swing-heel path of tick k"),
    Topic("/viz/tracking", F64, VISUALIZER, (), "O1, G1, heel: reference and actual at t_k, m; [reference, actual] x [O1, G1, heel] x xyz"),
)
# What the visualizer reads (it only subscribes; the plant waits for its ready with expect_visualizer).
VIZ_INPUTS = ("/gait/phase", "/joint_states", "/plant/key_points", "/gait/reference", "/plant/ground_cop",
              "/plant/ground_wrench/left", "/plant/ground_wrench/right")
TOPIC = {t.name: t for t in TOPICS + VIZ_TOPICS}
DATA_TOPICS = tuple(t.name for t in TOPICS)            # the graph's own data topics (no /viz/*)
VIZ_TOPIC_NAMES = tuple(t.name for t in VIZ_TOPICS)

# Handshake topics (std_msgs/String, JSON), latched; not recorded.
READY = "/humanoid_gait/ready"       # {"node": name}, once all of the node's links are matched
REPORT = "/humanoid_gait/report"     # {"node": name, "published": {topic: n}, ...} when the run ends
STOP = "/humanoid_gait/stop"         # {"reason": ...} from bringup: plant stops at the next tick boundary
STATUS = "/humanoid_gait/status"     # {"tick", "t", "phase", "cycles"} every status_every ticks
CONTROL_TYPE = String

# Data links: reliable and volatile. Lockstep keeps at most one message per topic in flight to a stage,
# so depth 1 would do for the stages; the depth is sized for the slowest reader (the recorder), whose
# unacknowledged samples the writer must hold: 1000 samples = 10 s of sim time of lag.
DATA_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                      reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
# Handshake: latched, so a late joiner still sees every node's last ready/report message.
LATCHED_QOS = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                         reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.TRANSIENT_LOCAL)


def inputs_of(node: str) -> tuple[Topic, ...]:
    return tuple(t for t in TOPICS if node in t.subscribers)


def outputs_of(node: str) -> tuple[Topic, ...]:
    return tuple(t for t in TOPICS + VIZ_TOPICS if t.publisher == node)


# --- stamps -------------------------------------------------------------------------------------
class TickClock:
    """tick <-> stamp for a fixed tick period (integer nanoseconds, so stamps never drift)."""

    def __init__(self, tick_period_s: float):
        self.period_ns = int(round(tick_period_s * NS_PER_S))
        if self.period_ns <= 0:
            raise ValueError("tick_period must be positive")

    def stamp_ns(self, tick: int) -> int:
        return tick * self.period_ns

    def fill(self, stamp, tick: int) -> None:
        """Set a builtin_interfaces/Time to t_k."""
        stamp.sec, stamp.nanosec = divmod(self.stamp_ns(tick), NS_PER_S)

    def tick_of(self, stamp) -> int:
        ns = stamp.sec * NS_PER_S + stamp.nanosec
        tick, rest = divmod(ns, self.period_ns)
        if rest:
            raise ValueError(f"stamp {ns} ns is not on the {self.period_ns} ns tick grid")
        return tick


# --- arrays ---------------------------------------------------------------------------------------
def _f64(values) -> array.array:
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


class ArrayCodec:
    """A Float64MultiArray of fixed shape and labels, with the (tick, t[, extra...]) header in its
    padding; `extra_header` is the number of further header values (e.g. the reference's phase, dt)."""

    def __init__(self, labels_per_dim: Sequence[Sequence[str]], extra_header: int = 0):
        self.header_len = HEADER_LEN + extra_header
        self.shape = tuple(len(labels) for labels in labels_per_dim)
        self.size = int(np.prod(self.shape))
        dims, stride = [], self.size
        for labels in labels_per_dim:
            dims.append(MultiArrayDimension(label=",".join(labels), size=len(labels), stride=stride))
            stride //= max(len(labels), 1)
        self._msg = Float64MultiArray()
        self._msg.layout.dim = dims
        self._msg.layout.data_offset = self.header_len
        # the serialized form (humanoid_gait.nodes.cdr): constant prefix + header and values
        n = self.header_len + self.size
        self.prefix = cdr.multiarray_prefix([(d.label, d.size, d.stride) for d in dims], self.header_len, n)
        self.nbytes = len(self.prefix) + 8 * n
        self._buf = np.zeros(n)
        if not _verified_layout(self):
            raise AssertionError(f"hand-built CDR of a {self.shape} Float64MultiArray does not read back")

    def encode(self, tick: int, t: float, values, extra: Sequence[float] = ()) -> Float64MultiArray:
        """The (reused) message for tick k; publish it before encoding the next one."""
        values = np.asarray(values, dtype=np.float64)
        if values.size != self.size:
            raise ValueError(f"expected {self.size} values ({self.shape}), got {values.shape}")
        if len(extra) != self.header_len - HEADER_LEN:
            raise ValueError(f"expected {self.header_len - HEADER_LEN} extra header values")
        header = [float(tick), float(t), *map(float, extra)]
        self._msg.data = _f64(np.concatenate((header, values.ravel())))
        return self._msg

    def cdr(self, tick: int, t: float, values, extra: Sequence[float] = ()) -> tuple[bytes, np.ndarray]:
        """The serialized message of tick k (what encode() would give, serialized) and the float64
        values it carries (header and payload; for the caller's finiteness check)."""
        values = np.asarray(values, dtype=np.float64)
        if values.size != self.size:
            raise ValueError(f"expected {self.size} values ({self.shape}), got {values.shape}")
        hl = self.header_len
        if len(extra) != hl - HEADER_LEN:
            raise ValueError(f"expected {hl - HEADER_LEN} extra header values")
        buf = self._buf
        buf[0] = tick
        buf[1] = t
        if extra:
            buf[HEADER_LEN:hl] = extra
        buf[hl:] = values.ravel()
        return self.prefix + buf.tobytes(), buf

    def values_of(self, data: bytes) -> np.ndarray | None:
        """The float64 data (header and payload, read-only) of a serialized message with exactly this
        layout as cdr() writes it, else None (another layout, or another writer's padding)."""
        if len(data) == self.nbytes and data.startswith(self.prefix):
            return np.frombuffer(data, dtype=np.float64, offset=len(self.prefix))
        return None


def _verified_layout(codec: ArrayCodec) -> bool:
    """Whether rclpy reads the hand-built serialized form back as the codec's message."""
    from rclpy.serialization import deserialize_message
    values = np.arange(codec.size, dtype=float)
    data, _ = codec.cdr(3, 0.03, values, [0.5] * (codec.header_len - HEADER_LEN))
    msg = deserialize_message(data, Float64MultiArray)
    ref = codec._msg
    return (msg.layout.data_offset == ref.layout.data_offset
            and [(d.label, d.size, d.stride) for d in msg.layout.dim]
            == [(d.label, d.size, d.stride) for d in ref.layout.dim]
            and list(msg.data) == [3.0, 0.03] + [0.5] * (codec.header_len - HEADER_LEN) + values.tolist())


def decode_array(msg: Float64MultiArray) -> tuple[int, float, np.ndarray, tuple[tuple[str, ...], ...]]:
    """(tick, t, payload shaped by the layout, labels per dim)."""
    data = np.frombuffer(msg.data, dtype=np.float64) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.float64)
    offset = msg.layout.data_offset
    if offset < HEADER_LEN:
        raise ValueError("Float64MultiArray without the (tick, t) header")
    shape = tuple(d.size for d in msg.layout.dim)
    payload = data[offset:].reshape(shape) if shape else data[offset:]
    labels = tuple(tuple(d.label.split(",")) if d.label else () for d in msg.layout.dim)
    return int(data[0]), float(data[1]), payload.copy(), labels


def header_of(msg: Float64MultiArray) -> tuple[float, ...]:
    """All header values (tick, t, extra...) of an array message."""
    return tuple(msg.data[:msg.layout.data_offset])
