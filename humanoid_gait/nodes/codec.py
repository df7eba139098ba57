"""Message <-> core value conversions shared by the stage nodes (pure data, no physics)."""
from __future__ import annotations

import array
import functools
import math
import struct

import numpy as np
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray

from . import cdr
from . import contract as c


def joint_names() -> tuple[str, ...]:
    from humanoid_gait.model.names import JOINT_NAMES
    return JOINT_NAMES


def key_point_names() -> tuple[str, ...]:
    from humanoid_gait.model.names import KEY_POINTS
    return KEY_POINTS


def phase_codec() -> c.ArrayCodec:
    return c.ArrayCodec([("phase",)])


# The layouts the decoders expect, built once (their prefixes are what the fast path compares).
@functools.lru_cache(maxsize=None)
def expected_codec(labels_per_dim: tuple[tuple[str, ...], ...], extra_header: int = 0) -> c.ArrayCodec:
    return c.ArrayCodec(labels_per_dim, extra_header=extra_header)


def key_points_codec() -> c.ArrayCodec:
    return c.ArrayCodec([key_point_names(), ("x", "y", "z")])


def key_point_states_codec() -> c.ArrayCodec:
    """Key points and their velocities: 2 x 6 x 3."""
    return c.ArrayCodec([("position", "velocity"), key_point_names(), ("x", "y", "z")])


def joint_vector_codec() -> c.ArrayCodec:
    return c.ArrayCodec([joint_names()])


class JointStateCodec:
    """JointState with the 12 joints theta2..theta13; one reused message object."""

    def __init__(self, tick_clock: c.TickClock):
        self.tick_clock = tick_clock
        self._msg = JointState()
        self._msg.name = list(joint_names())
        self._layouts: dict[tuple[str, ...], cdr.JointStateLayout] = {}

    def layout(self, fields: tuple[str, ...]) -> cdr.JointStateLayout:
        """The serialized layout with these fields non-empty (12 values each), the others empty."""
        layout = self._layouts.get(fields)
        if layout is None:
            layout = self._layouts[fields] = cdr.JointStateLayout(self._msg.name, fields)
            probe = [np.arange(len(self._msg.name), dtype=float) + i for i in range(len(fields))]
            cdr.verify_round_trip(layout.encode(7, self.tick_clock.period_ns, *probe), JointState, lambda m: (
                list(m.name) == list(self._msg.name) and m.header.frame_id == ""
                and self.tick_clock.tick_of(m.header.stamp) == 7
                and all(list(getattr(m, f)) == (probe[fields.index(f)].tolist() if f in fields else [])
                        for f in ("position", "velocity", "effort"))))
        return layout

    def cdr(self, tick: int, position=None, velocity=None, effort=None) -> tuple[bytes, list[np.ndarray]]:
        """The serialized message encode() would give (a None field is empty), and its values."""
        fields, values = [], []
        for field, v in (("position", position), ("velocity", velocity), ("effort", effort)):
            if v is not None:
                fields.append(field)
                values.append(np.asarray(v, dtype=np.float64).reshape(-1))
        n = len(self._msg.name)
        if any(v.size != n for v in values):
            # not the one-value-per-joint layout: serialize the message as it is
            from rclpy.serialization import serialize_message
            return serialize_message(self.encode(tick, position, velocity, effort)), values
        layout = self._layouts.get(tuple(fields)) or self.layout(tuple(fields))
        return layout.encode(tick, self.tick_clock.period_ns, *values), values

    def encode(self, tick: int, position=None, velocity=None, effort=None) -> JointState:
        self.tick_clock.fill(self._msg.header.stamp, tick)
        self._msg.position = c._f64(position) if position is not None else c._f64([])
        self._msg.velocity = c._f64(velocity) if velocity is not None else c._f64([])
        self._msg.effort = c._f64(effort) if effort is not None else c._f64([])
        return self._msg

    def decode(self, msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
        """(tick, q, qd), q and qd in the core's joint order; BadMessage unless the names are the 12
        joints, position and velocity 12 finite values each and the stamp on the tick grid. `msg` is a
        JointState or its serialized form."""
        if isinstance(msg, (bytes, bytearray, memoryview)):
            msg = bytes(msg)
            layout = self.layout(("position", "velocity"))
            if layout.match(msg):
                q, qd = layout.values(msg)
                tick, rest = divmod(layout.stamp_ns(msg), self.tick_clock.period_ns)
                if not rest and math.isfinite(sum(q.data) + sum(qd.data)):
                    return tick, q, qd
            from rclpy.serialization import deserialize_message
            msg = deserialize_message(msg, JointState)          # the full check says what is wrong
        check_joint_state(msg, tuple(self._msg.name))
        q = np.array(msg.position, dtype=np.float64)
        qd = np.array(msg.velocity, dtype=np.float64)
        try:
            tick = self.tick_clock.tick_of(msg.header.stamp)
        except ValueError as error:
            raise BadMessage(str(error)) from None
        return tick, q, qd


class ReferenceCodec:
    """Reference as a 2 x n array: dim[0] "p_des,v_des", dim[1] the labels (they change with the
    phase: 9 in single, 6 in double support); header (tick, t, phase, dt = prediction range, s)."""

    def __init__(self):
        self._codecs: dict[tuple[str, ...], c.ArrayCodec] = {}

    def _codec(self, labels) -> c.ArrayCodec:
        labels = tuple(labels)
        codec = self._codecs.get(labels)
        if codec is None:
            codec = self._codecs[labels] = c.ArrayCodec([("p_des", "v_des"), labels], extra_header=2)
        return codec

    def encode(self, tick: int, t: float, ref):
        values = np.vstack([np.asarray(ref.p_des, float).ravel(), np.asarray(ref.v_des, float).ravel()])
        return self._codec(ref.labels).encode(tick, t, values, extra=(ref.phase, ref.dt))

    def cdr(self, tick: int, t: float, ref) -> tuple[bytes, np.ndarray]:
        """The serialized message of encode(), and its float64 values."""
        values = np.concatenate([np.asarray(ref.p_des, float).ravel(), np.asarray(ref.v_des, float).ravel()])
        return self._codec(ref.labels).cdr(tick, t, values, extra=(ref.phase, ref.dt))

    @staticmethod
    def decode(msg):
        """(tick, t, the core's Reference); BadMessage unless it is 2 x n with the labels of a
        single- or double-support reference, a known phase, dt > 0 and every value finite. `msg` is a
        Float64MultiArray or its serialized form."""
        if isinstance(msg, (bytes, bytearray, memoryview)):
            msg = bytes(msg)
            for name in REFERENCE_KINDS:
                decoder = array_decoder(name)
                got = decoder.fast(msg)
                if got is None:
                    continue
                (tick, t, phase, dt), payload = got
                if dt > 0 and phase in (0.0, 1.0, 2.0, 3.0):
                    return int(tick), t, make_reference(int(phase), decoder.labels[1], payload[0], payload[1],
                                                        dt)
                break
            msg = _deserialize_array(msg)                        # the full check says what is wrong
        sizes = tuple(int(d.size) for d in msg.layout.dim)
        if len(sizes) != 2 or sizes[0] != 2:
            raise BadMessage(f"layout {sizes}, expected (2, n): p_des, v_des x labels")
        labels = tuple(msg.layout.dim[1].label.split(","))
        if labels not in reference_labels():
            raise BadMessage(f"reference labels {msg.layout.dim[1].label[:80]!r} are neither the "
                             f"single- nor the double-support set")
        tick, t, payload, header = checked_array(msg, sizes, header_len=c.HEADER_LEN + 2,
                                                 labels=(("p_des", "v_des"), labels))
        phase, dt = _phase_value(header[2]), header[3]
        if not dt > 0:
            raise BadMessage(f"prediction range dt = {float(dt)!r}, expected > 0")
        return tick, t, make_reference(phase, labels, payload[0].copy(), payload[1].copy(), dt)


REFERENCE_KINDS = ("reference_ss", "reference_ds", "reference_ss_preview", "reference_ds_preview")
"""The label sets a reference may carry: the thesis gait's (gait/reference.py) and the feasible
gait's (gait/zmp_reference.py), single and double support, in this order."""


def reference_labels() -> tuple[tuple[str, ...], ...]:
    from humanoid_gait.gait import reference, zmp_reference
    return (tuple(reference.SS_LABELS), tuple(reference.DS_LABELS),
            tuple(zmp_reference.SS_LABELS), tuple(zmp_reference.DS_LABELS))


def make_reference(phase, labels, p_des, v_des, dt):
    """Rebuild the core's Reference value object."""
    from humanoid_gait.gait.reference import Reference
    return Reference(phase=phase, labels=tuple(labels), p_des=p_des, v_des=v_des, dt=dt)


# --- input checks ------------------------------------------------------------------------------------
# Every stage decodes its inputs with these: a message of the wrong size or layout, with a NaN/Inf, an
# unknown phase or a stamp off the tick grid raises BadMessage (the node rejects and counts it, and
# never acts on it). Checking costs a few microseconds per message.
MAX_TICK = 2 ** 53              # ticks are integers carried as float64


class BadMessage(ValueError):
    """An input message a stage must not act on; the text says why."""


def _values(msg) -> np.ndarray:
    return np.frombuffer(msg.data, dtype=np.float64) if isinstance(msg.data, array.array) \
        else np.asarray(msg.data, dtype=np.float64)


def _check_tick(value) -> int:
    if not np.isfinite(value) or value != int(value) or not 0 <= value < MAX_TICK:
        raise BadMessage(f"tick {float(value)!r} in the header is not a whole number >= 0")
    return int(value)


def _nonfinite(values: np.ndarray, labels=None) -> str:
    bad = np.flatnonzero(~np.isfinite(values.ravel()))
    names = [str(labels[i]) if labels is not None and i < len(labels) else str(i) for i in bad[:4]]
    more = f" (+{len(bad) - 4} more)" if len(bad) > 4 else ""
    return f"{len(bad)} non-finite value(s) at {', '.join(names)}{more}"


def checked_array(msg, shape: tuple[int, ...], *, header_len: int = c.HEADER_LEN,
                  labels: tuple[tuple[str, ...], ...] | None = None, finite: bool = True,
                  tick_period: float | None = None):
    """(tick, t, payload of `shape`, header) of a Float64MultiArray of the contract, or BadMessage:
    the data_offset, the dims (sizes and, if given, labels) and the length must be as expected, the
    header (tick, t, ...) and, with `finite`, the payload finite; with `tick_period`, t = tick * period."""
    layout = msg.layout
    if layout.data_offset != header_len:
        raise BadMessage(f"data_offset {layout.data_offset}, expected {header_len} (tick, t header)")
    sizes = tuple(int(d.size) for d in layout.dim)
    if sizes != tuple(shape):
        raise BadMessage(f"layout {sizes}, expected {tuple(shape)}")
    data = _values(msg)
    want = header_len + int(np.prod(shape))
    if data.size != want:
        raise BadMessage(f"{data.size} values, expected {want} ({header_len} header + {tuple(shape)})")
    if labels is not None:
        for i, (dim, names) in enumerate(zip(layout.dim, labels)):
            if dim.label != ",".join(names):
                raise BadMessage(f"dim {i} labelled {dim.label[:60]!r}, expected {','.join(names)[:60]!r}")
    header = data[:header_len]
    if not np.all(np.isfinite(header)):
        raise BadMessage(f"header {tuple(map(float, header))}: {_nonfinite(header)}")
    tick = _check_tick(header[0])
    t = float(header[1])
    if tick_period is not None and abs(t - tick * tick_period) > 1e-6 * max(1.0, abs(t)):
        raise BadMessage(f"t = {t!r} s does not belong to tick {tick} ({tick * tick_period:g} s)")
    payload = data[header_len:].reshape(shape).copy()
    if finite and not np.all(np.isfinite(payload)):
        flat_labels = labels[-1] if labels is not None and len(labels) == 1 else None
        raise BadMessage(_nonfinite(payload, flat_labels))
    return tick, t, payload, tuple(float(v) for v in header)


def _all_finite(values) -> bool:
    """Whether every value is finite, in one pass: a sum of finite values is finite unless it
    overflows (then a full check follows anyway); NaN and +-Inf make it non-finite."""
    if isinstance(values, np.ndarray):
        if values.dtype == np.float64 and values.flags.c_contiguous:
            return math.isfinite(sum(memoryview(values).cast("B").cast("d")))
        return math.isfinite(float(np.sum(values, dtype=np.float64)))
    return math.isfinite(sum(values))


def _deserialize_array(data: bytes):
    from rclpy.serialization import deserialize_message
    return deserialize_message(data, Float64MultiArray)


class ArrayDecoder:
    """checked_array() of the serialized form of one Float64MultiArray layout: the fast way when the
    bytes have exactly the layout the graph's own writers give it (humanoid_gait.nodes.cdr), else (or
    when a check fails) deserialized and checked by checked_array(), which says what is wrong."""

    def __init__(self, labels: tuple[tuple[str, ...], ...], extra_header: int = 0, finite: bool = True):
        self.codec = expected_codec(labels, extra_header)
        self.labels, self.finite = labels, finite
        self.shape, self.header_len = self.codec.shape, self.codec.header_len
        self.prefix, self.nbytes = self.codec.prefix, self.codec.nbytes
        self.offset = len(self.prefix)
        self.payload_offset = self.offset + 8 * self.header_len
        self.header = struct.Struct(f"<{self.header_len}d")

    def fast(self, data: bytes):
        """(header values, payload) of bytes of exactly this layout whose values pass the checks (finite
        header and, with `finite`, payload; a whole tick >= 0), else None."""
        if len(data) != self.nbytes or not data.startswith(self.prefix):
            return None
        header = self.header.unpack_from(data, self.offset)
        tick = header[0]
        if not (math.isfinite(sum(header)) and tick == int(tick) and 0 <= tick < MAX_TICK):
            return None
        view = memoryview(data)
        if self.finite and not math.isfinite(sum(view[self.payload_offset:].cast("d"))):
            return None
        payload = np.frombuffer(data, dtype=np.float64, offset=self.payload_offset).reshape(self.shape).copy()
        return header, payload

    def __call__(self, data):
        data = bytes(data)
        got = self.fast(data)
        if got is not None:
            header, payload = got
            return int(header[0]), header[1], payload, header
        return checked_array(_deserialize_array(data), self.shape, header_len=self.header_len,
                             labels=self.labels, finite=self.finite)


@functools.lru_cache(maxsize=None)
def array_decoder(name: str) -> ArrayDecoder:
    """The decoder of one kind of input (built on first use: the labels come from the core's names)."""
    if name == "phase":
        return ArrayDecoder((("phase",),), finite=False)
    if name == "key_points":
        return ArrayDecoder((key_point_names(), ("x", "y", "z")))
    if name == "key_point_states":
        return ArrayDecoder((("position", "velocity"), key_point_names(), ("x", "y", "z")))
    if name == "joint_vector":
        return ArrayDecoder((joint_names(),))
    if name in REFERENCE_KINDS:
        labels = reference_labels()[REFERENCE_KINDS.index(name)]
        return ArrayDecoder((("p_des", "v_des"), labels), extra_header=2)
    raise KeyError(name)


def _checked(msg, name: str):
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return array_decoder(name)(msg)
    d = array_decoder(name)
    return checked_array(msg, d.shape, labels=d.labels, finite=d.finite)


def _phase_value(value) -> int:
    if not np.isfinite(value) or value != int(value) or int(value) not in (0, 1, 2, 3):
        raise BadMessage(f"unknown phase {float(value)!r} (expected 0 LDS, 1 LSS, 2 RDS, 3 RSS)")
    return int(value)


def decode_phase(msg) -> tuple[int, float, int]:
    """(tick, t, phase id) of a phase message (or its serialized form); BadMessage unless it is one
    known phase id."""
    tick, t, payload, _ = _checked(msg, "phase")
    return tick, t, _phase_value(payload[0])


def decode_key_points(msg) -> tuple[int, float, np.ndarray]:
    """(tick, t, 6 x 3 key-point positions) of /plant/pre_switch/key_points."""
    tick, t, payload, _ = _checked(msg, "key_points")
    return tick, t, payload


def decode_key_point_states(msg) -> tuple[int, float, np.ndarray]:
    """(tick, t, 2 x 6 x 3 positions and velocities) of /plant/key_points."""
    tick, t, payload, _ = _checked(msg, "key_point_states")
    return tick, t, payload


def decode_joint_vector(msg) -> tuple[int, float, np.ndarray]:
    """(tick, t, 12-vector theta2..theta13) of /control/command_accel or /control/torques."""
    tick, t, payload, _ = _checked(msg, "joint_vector")
    return tick, t, payload


def check_joint_state(msg, names: tuple[str, ...], fields=("position", "velocity")) -> None:
    """BadMessage unless the JointState names the 12 joints and `fields` hold 12 finite values."""
    if tuple(msg.name) != tuple(names):
        raise BadMessage(f"joint names {list(msg.name)[:4]}..., expected {names[0]}..{names[-1]}")
    for field in fields:
        values = np.asarray(getattr(msg, field), dtype=np.float64)
        if values.shape != (len(names),):
            raise BadMessage(f"{field}: {values.size} values, expected {len(names)}")
        if not np.all(np.isfinite(values)):
            raise BadMessage(f"{field}: {_nonfinite(values, names)}")


def check_finite_output(topic: str, msg) -> None:
    """A stage never publishes a non-finite value (the plant's CoP uses NaN for 'no contact', its joint points for 'not in the phase')."""
    if topic in NAN_ALLOWED:
        return
    if hasattr(msg, "layout"):
        values = _values(msg)
    elif hasattr(msg, "position"):
        values = np.concatenate([np.asarray(msg.position, float), np.asarray(msg.velocity, float),
                                 np.asarray(msg.effort, float)])
    else:
        return
    if not np.all(np.isfinite(values)):
        from humanoid_gait.errors import NumericalFailure
        raise NumericalFailure(f"computed a non-finite {topic}: {_nonfinite(values)}")


def check_finite_values(topic: str, values) -> None:
    """check_finite_output() of the values (header and payload, or a JointState's fields) of a
    message about to be published in serialized form."""
    if topic in NAN_ALLOWED:
        return
    arrays = values if isinstance(values, list) else [values]
    if all(_all_finite(v) for v in arrays):
        return
    flat = np.concatenate([np.asarray(v, float).ravel() for v in arrays]) if arrays else np.zeros(0)
    if not np.all(np.isfinite(flat)):
        from humanoid_gait.errors import NumericalFailure
        raise NumericalFailure(f"computed a non-finite {topic}: {_nonfinite(flat)}")


NAN_ALLOWED = frozenset({"/plant/ground_cop", "/plant/joint_points", "/viz/tracking"})
