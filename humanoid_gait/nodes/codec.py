"""Message <-> core value conversions of the stage nodes (pure data, no physics): the array codec of
each layout of the topic table (humanoid_gait.topics), the joint-state, wrench and reference codecs,
and the input checks. The byte-level forms are humanoid_gait.bag.cdr's; every layout is checked
against rclpy's own deserializer when it is built.
"""
from __future__ import annotations

import array
import functools
import math
import struct
from typing import Sequence

import numpy as np
from geometry_msgs.msg import WrenchStamped
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, MultiArrayDimension

from .. import topics as T
from ..bag import cdr
from ..errors import NumericalFailure
from ..gait.reference import Reference
from ..model.names import JOINT_NAMES
from . import contract as c

REFERENCE_LAYOUTS = T.GAIT_REFERENCE.layouts           # each gait's single and double support


def verify_round_trip(data: bytes, msg_type, check) -> None:
    """Deserialize `data` with rclpy and assert `check(msg)`: the hand-built layout is what rclpy
    reads (run once per layout, when it is built)."""
    msg = deserialize_message(data, msg_type)
    if not check(msg):
        raise AssertionError(f"hand-built CDR of {msg_type.__name__} does not read back as expected")


# --- arrays ---------------------------------------------------------------------------------------
def _f64(values) -> array.array:
    out = array.array("d")
    out.frombytes(np.ascontiguousarray(values, dtype=np.float64).tobytes())
    return out


class ArrayCodec:
    """A Float64MultiArray of one layout of the topic table (fixed shape and labels), with the
    (tick, t[, extra...]) header in its padding."""

    def __init__(self, layout: T.ArrayLayout):
        self.layout = layout
        self.header_len = layout.header_len
        self.shape = layout.shape
        self.size = int(np.prod(self.shape))
        dims, stride = [], self.size
        for labels in layout.dims:
            dims.append(MultiArrayDimension(label=",".join(labels), size=len(labels), stride=stride))
            stride //= max(len(labels), 1)
        self._msg = Float64MultiArray()
        self._msg.layout.dim = dims
        self._msg.layout.data_offset = self.header_len
        # the serialized form (humanoid_gait.bag.cdr): constant prefix + header and values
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
        if len(extra) != self.header_len - T.HEADER_LEN:
            raise ValueError(f"expected {self.header_len - T.HEADER_LEN} extra header values")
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
        if len(extra) != hl - T.HEADER_LEN:
            raise ValueError(f"expected {hl - T.HEADER_LEN} extra header values")
        buf = self._buf
        buf[0] = tick
        buf[1] = t
        if extra:
            buf[T.HEADER_LEN:hl] = extra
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
    values = np.arange(codec.size, dtype=float)
    data, _ = codec.cdr(3, 0.03, values, [0.5] * (codec.header_len - T.HEADER_LEN))
    msg = deserialize_message(data, Float64MultiArray)
    ref = codec._msg
    return (msg.layout.data_offset == ref.layout.data_offset
            and [(d.label, d.size, d.stride) for d in msg.layout.dim]
            == [(d.label, d.size, d.stride) for d in ref.layout.dim]
            and list(msg.data) == [3.0, 0.03] + [0.5] * (codec.header_len - T.HEADER_LEN) + values.tolist())


def decode_array(msg: Float64MultiArray) -> tuple[int, float, np.ndarray, tuple[tuple[str, ...], ...]]:
    """(tick, t, payload shaped by the layout, labels per dim), unchecked (NaN passes)."""
    data = _values(msg)
    offset = msg.layout.data_offset
    if offset < T.HEADER_LEN:
        raise ValueError("Float64MultiArray without the (tick, t) header")
    shape = tuple(d.size for d in msg.layout.dim)
    payload = data[offset:].reshape(shape) if shape else data[offset:]
    labels = tuple(tuple(d.label.split(",")) if d.label else () for d in msg.layout.dim)
    return int(data[0]), float(data[1]), payload.copy(), labels


# The layouts the decoders expect, built once (their prefixes are what the fast path compares).
@functools.lru_cache(maxsize=None)
def expected_codec(layout: T.ArrayLayout) -> ArrayCodec:
    return ArrayCodec(layout)


def wrench_layout(frame_id: str, tick_clock: c.TickClock) -> cdr.WrenchLayout:
    """The serialized form of a WrenchStamped with this frame_id, checked against rclpy's reader."""
    layout = cdr.WrenchLayout(frame_id)
    data = layout.encode(7, tick_clock.period_ns, (1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
    verify_round_trip(data, WrenchStamped, lambda m: (
        m.header.frame_id == frame_id and tick_clock.tick_of(m.header.stamp) == 7
        and (m.wrench.force.x, m.wrench.force.y, m.wrench.force.z, m.wrench.torque.x, m.wrench.torque.y,
             m.wrench.torque.z) == (1.0, 2.0, 3.0, 4.0, 5.0, 6.0)))
    return layout


class JointStateCodec:
    """JointState with the 12 joints theta2..theta13; one reused message object."""

    def __init__(self, tick_clock: c.TickClock):
        self.tick_clock = tick_clock
        self._msg = JointState()
        self._msg.name = list(JOINT_NAMES)
        self._layouts: dict[tuple[str, ...], cdr.JointStateLayout] = {}

    def layout(self, fields: tuple[str, ...]) -> cdr.JointStateLayout:
        """The serialized layout with these fields non-empty (12 values each), the others empty."""
        layout = self._layouts.get(fields)
        if layout is None:
            layout = self._layouts[fields] = cdr.JointStateLayout(self._msg.name, fields)
            probe = [np.arange(len(self._msg.name), dtype=float) + i for i in range(len(fields))]
            verify_round_trip(layout.encode(7, self.tick_clock.period_ns, *probe), JointState, lambda m: (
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
            return serialize_message(self.encode(tick, position, velocity, effort)), values
        layout = self._layouts.get(tuple(fields)) or self.layout(tuple(fields))
        return layout.encode(tick, self.tick_clock.period_ns, *values), values

    def encode(self, tick: int, position=None, velocity=None, effort=None) -> JointState:
        self.tick_clock.fill(self._msg.header.stamp, tick)
        self._msg.position = _f64(position) if position is not None else _f64([])
        self._msg.velocity = _f64(velocity) if velocity is not None else _f64([])
        self._msg.effort = _f64(effort) if effort is not None else _f64([])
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
        self._codecs = {layout.dims[1]: ArrayCodec(layout) for layout in REFERENCE_LAYOUTS}

    def _codec(self, labels) -> ArrayCodec:
        return self._codecs[tuple(labels)]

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
            for layout in REFERENCE_LAYOUTS:
                decoder = array_decoder(layout)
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
        if labels not in tuple(layout.dims[1] for layout in REFERENCE_LAYOUTS):
            raise BadMessage(f"reference labels {msg.layout.dim[1].label[:80]!r} are neither the "
                             f"single- nor the double-support set")
        tick, t, payload, header = checked_array(msg, sizes, header_len=REFERENCE_LAYOUTS[0].header_len,
                                                 labels=(("p_des", "v_des"), labels))
        phase, dt = _phase_value(header[2]), header[3]
        if not dt > 0:
            raise BadMessage(f"prediction range dt = {float(dt)!r}, expected > 0")
        return tick, t, make_reference(phase, labels, payload[0].copy(), payload[1].copy(), dt)


def make_reference(phase, labels, p_des, v_des, dt):
    """Rebuild the core's Reference value object."""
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


def checked_array(msg, shape: tuple[int, ...], *, header_len: int = T.HEADER_LEN,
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


def all_finite(values) -> bool:
    """Whether every value is finite, in one pass: a sum of finite values is finite unless it
    overflows (then a full check follows anyway); NaN and +-Inf make it non-finite."""
    if isinstance(values, np.ndarray):
        if values.dtype == np.float64 and values.flags.c_contiguous:
            return math.isfinite(sum(memoryview(values).cast("B").cast("d")))
        return math.isfinite(float(np.sum(values, dtype=np.float64)))
    return math.isfinite(sum(values))


def _deserialize_array(data: bytes) -> Float64MultiArray:
    return deserialize_message(data, Float64MultiArray)


class ArrayDecoder:
    """checked_array() of the serialized form of one Float64MultiArray layout: the fast way when the
    bytes have exactly the layout the graph's own writers give it (humanoid_gait.bag.cdr), else (or
    when a check fails) deserialized and checked by checked_array(), which says what is wrong."""

    def __init__(self, layout: T.ArrayLayout, finite: bool = True):
        self.codec = expected_codec(layout)
        self.labels, self.finite = layout.dims, finite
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
def array_decoder(layout: T.ArrayLayout) -> ArrayDecoder:
    """The decoder of one layout of the topic table. A phase's payload is not checked for finiteness
    here: decode_phase's check of the value says what is wrong."""
    return ArrayDecoder(layout, finite=layout != T.PHASE_LAYOUT)


def checked(msg, layout: T.ArrayLayout):
    """(tick, t, payload, header) of a message of `layout` or its serialized form; BadMessage unless it
    has the layout and finite values."""
    d = array_decoder(layout)
    if isinstance(msg, (bytes, bytearray, memoryview)):
        return d(msg)
    return checked_array(msg, d.shape, header_len=d.header_len, labels=d.labels, finite=d.finite)


def _phase_value(value) -> int:
    if not np.isfinite(value) or value != int(value) or int(value) not in (0, 1, 2, 3):
        raise BadMessage(f"unknown phase {float(value)!r} (expected 0 LDS, 1 LSS, 2 RDS, 3 RSS)")
    return int(value)


def decode_phase(msg) -> tuple[int, float, int]:
    """(tick, t, phase id) of a phase message (or its serialized form); BadMessage unless it is one
    known phase id."""
    tick, t, payload, _ = checked(msg, T.PHASE_LAYOUT)
    return tick, t, _phase_value(payload[0])


def decode_key_points(msg) -> tuple[int, float, np.ndarray]:
    """(tick, t, 6 x 3 key-point positions) of /plant/pre_switch/key_points."""
    tick, t, payload, _ = checked(msg, T.KEY_POINTS_LAYOUT)
    return tick, t, payload


def decode_key_point_states(msg) -> tuple[int, float, np.ndarray]:
    """(tick, t, 2 x 6 x 3 positions and velocities) of /plant/key_points."""
    tick, t, payload, _ = checked(msg, T.KEY_POINT_STATES_LAYOUT)
    return tick, t, payload


def decode_joint_vector(msg) -> tuple[int, float, np.ndarray]:
    """(tick, t, 12-vector theta2..theta13) of /control/command_accel or /control/torques."""
    tick, t, payload, _ = checked(msg, T.JOINT_VECTOR_LAYOUT)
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
    """A stage never publishes a non-finite value, but where the topic table allows NaN (the plant's CoP
    for 'no contact', its joint points for 'not in the phase')."""
    if topic in T.NAN_ALLOWED:
        return
    if hasattr(msg, "layout"):
        values = _values(msg)
    elif hasattr(msg, "position"):
        values = np.concatenate([np.asarray(msg.position, float), np.asarray(msg.velocity, float),
                                 np.asarray(msg.effort, float)])
    else:
        return
    if not np.all(np.isfinite(values)):
        raise NumericalFailure(f"computed a non-finite {topic}: {_nonfinite(values)}")


def check_finite_values(topic: str, values) -> None:
    """check_finite_output() of the values (header and payload, or a JointState's fields) of a
    message about to be published in serialized form."""
    if topic in T.NAN_ALLOWED:
        return
    arrays = values if isinstance(values, list) else [values]
    if all(all_finite(v) for v in arrays):
        return
    flat = np.concatenate([np.asarray(v, float).ravel() for v in arrays]) if arrays else np.zeros(0)
    if not np.all(np.isfinite(flat)):
        raise NumericalFailure(f"computed a non-finite {topic}: {_nonfinite(flat)}")

