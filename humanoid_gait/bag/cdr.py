"""Serialized (CDR) forms of the graph's messages, built and read without ROS: every byte-level
encoder and decoder of the project.

The graph's messages are the plain little-endian CDR (XCDR1) rmw_fastrtps writes, so every other reader
(the recorder, the visualizer, rosbags, `ros2 topic echo`) sees the same messages. Every message of one
topic has the same layout but for the numbers, so a message is a constant prefix (layout, labels,
names, sequence lengths; padding bytes zero) followed by float64 values. Building one is
`prefix + values.tobytes()`; reading one is "does it start with the prefix I would have written?"
plus `np.frombuffer`. Bytes from another writer (rclpy's serializer leaves padding bytes as they
were, a foreign publisher may use another layout) do not match; the node layer
(humanoid_gait.nodes.codec) deserializes those with rclpy and checks each layout against rclpy's
own reader when it builds it.

Stamps. Every data message of a run carries its tick: stamped types (JointState, WrenchStamped,
Clock) in their first field (builtin_interfaces/Time), Float64MultiArray in its leading padding
elements (humanoid_gait.topics: HEADER_LEN), a MarkerArray in its first marker's header.
`stamp_reader` gives the sim time of a serialized message by its type; the recorder and the live
view log each message at it.
"""
from __future__ import annotations

import struct
from typing import Callable, Optional, Sequence

import numpy as np

ENCAPSULATION = b"\x00\x01\x00\x00"     # CDR, little endian (representation id + options)
ENCAPSULATION_SIZE = len(ENCAPSULATION)  # alignment counts from here
NS_PER_S = 1_000_000_000
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
_TIME = struct.Struct("<iI")
_HEAD = struct.Struct("<IiI")           # the encapsulation (as one little-endian word) and a stamp
_ENCAPSULATION_WORD = _U32.unpack(ENCAPSULATION)[0]
LITTLE_ENDIAN_IDS = (0x01, 0x03)        # CDR_LE, PL_CDR_LE


# --- writing ------------------------------------------------------------------------------------
class CdrWriter:
    """Appends CDR primitives; alignment is relative to the end of the encapsulation header."""

    def __init__(self):
        self.buf = bytearray(ENCAPSULATION)

    def align(self, n: int) -> None:
        self.buf += b"\0" * (-(len(self.buf) - ENCAPSULATION_SIZE) % n)

    def u32(self, v: int) -> None:
        self.align(4)
        self.buf += _U32.pack(v)

    def i32(self, v: int) -> None:
        self.align(4)
        self.buf += struct.pack("<i", v)

    def string(self, s: str) -> None:
        data = s.encode() + b"\0"
        self.u32(len(data))
        self.buf += data

    def f64_sequence_head(self, n: int) -> None:
        """The length of a float64 sequence, and the padding before its first element."""
        self.u32(n)
        if n:
            self.align(8)

    def f64s(self, values) -> None:
        self.align(8)
        self.buf += np.ascontiguousarray(values, dtype="<f8").tobytes()

    def bytes(self) -> bytes:
        return bytes(self.buf)


def multiarray_prefix(dims: Sequence[tuple[str, int, int]], data_offset: int, n: int) -> bytes:
    """std_msgs/Float64MultiArray up to its first data element: layout.dim (label, size, stride),
    layout.data_offset, the length n of data and the padding before it."""
    w = CdrWriter()
    w.u32(len(dims))
    for label, size, stride in dims:
        w.string(label)
        w.u32(size)
        w.u32(stride)
    w.u32(data_offset)
    w.f64_sequence_head(n)
    return w.bytes()


def stamp_bytes(tick: int, period_ns: int) -> bytes:
    """builtin_interfaces/Time of tick k (the first field of Clock and of every Header)."""
    sec, nanosec = divmod(tick * period_ns, NS_PER_S)
    return _TIME.pack(sec, nanosec)


def clock_cdr(tick: int, period_ns: int) -> bytes:
    """rosgraph_msgs/Clock of tick k."""
    return ENCAPSULATION + stamp_bytes(tick, period_ns)


class JointStateLayout:
    """sensor_msgs/JointState with fixed joint names and frame_id "", position/velocity/effort each
    either empty or one value per joint: header stamp | middle | values of the non-empty fields."""

    def __init__(self, names: Sequence[str], fields: Sequence[str]):
        self.names = tuple(names)
        self.fields = tuple(fields)
        n = len(self.names)
        w = CdrWriter()
        w.i32(0)
        w.u32(0)                      # stamp, replaced per message
        self.stamp_end = len(w.buf)
        w.string("")                  # frame_id
        w.u32(n)
        for name in self.names:
            w.string(name)
        # the three float64 sequences; only a sequence's length and padding are constant: the values
        # of each non-empty field follow its head, so the message is head0 vals0 head1 vals1 ...
        self.segments: list[bytes] = []        # constant bytes before each field's values (and the tail)
        self.offsets: list[int] = []           # where each non-empty field's values start
        start = self.stamp_end
        for field in ("position", "velocity", "effort"):
            count = n if field in self.fields else 0
            w.f64_sequence_head(count)
            if count:
                self.segments.append(bytes(w.buf[start:]))
                self.offsets.append(len(w.buf))
                w.buf += b"\0" * (8 * n)
                start = len(w.buf)
        self.tail = bytes(w.buf[start:])       # heads of the empty fields after the last values
        self.size = len(w.buf)
        self.n = n

    def encode(self, tick: int, period_ns: int, *values) -> bytes:
        """The message of tick k; `values`: one float64 array of n per non-empty field."""
        sec, nanosec = divmod(tick * period_ns, NS_PER_S)
        parts = [_HEAD.pack(_ENCAPSULATION_WORD, sec, nanosec)]
        for segment, v in zip(self.segments, values):
            parts.append(segment)
            parts.append(v.tobytes())
        parts.append(self.tail)
        return b"".join(parts)

    def match(self, data: bytes) -> bool:
        """Whether `data` has exactly this layout (then values() reads it)."""
        if len(data) != self.size or data[:ENCAPSULATION_SIZE] != ENCAPSULATION:
            return False
        pos = self.stamp_end
        for segment, offset in zip(self.segments, self.offsets):
            if data[pos:offset] != segment:
                return False
            pos = offset + 8 * self.n
        return data[pos:] == self.tail

    def stamp_ns(self, data: bytes) -> int:
        sec, nanosec = _TIME.unpack_from(data, ENCAPSULATION_SIZE)
        return sec * NS_PER_S + nanosec

    def values(self, data: bytes) -> list[np.ndarray]:
        """The non-empty fields' values (writable copies), in the order of `fields`."""
        return [np.frombuffer(data, dtype="<f8", count=self.n, offset=o).copy() for o in self.offsets]


class WrenchLayout:
    """geometry_msgs/WrenchStamped with a fixed frame_id: stamp | frame_id | 6 float64."""

    def __init__(self, frame_id: str):
        w = CdrWriter()
        w.i32(0)
        w.u32(0)
        w.string(frame_id)
        w.align(8)
        self.middle = bytes(w.buf[_HEAD.size:])

    def encode(self, tick: int, period_ns: int, force, torque) -> bytes:
        sec, nanosec = divmod(tick * period_ns, NS_PER_S)
        return b"".join((_HEAD.pack(_ENCAPSULATION_WORD, sec, nanosec), self.middle, _f64_bytes(force),
                         _f64_bytes(torque)))


def _f64_bytes(values) -> bytes:
    """3 float64 as bytes (numpy arrays without a per-element round trip through Python floats)."""
    if isinstance(values, np.ndarray) and values.dtype == np.float64 and values.size == 3:
        return values.tobytes()
    return struct.pack("<3d", *map(float, values))


# --- reading ------------------------------------------------------------------------------------
def _require_little_endian(data: bytes) -> None:
    if data[1] not in LITTLE_ENDIAN_IDS:
        raise ValueError("only little-endian CDR is supported")


def leading_time_ns(data: bytes) -> int:
    """Stamp of a message whose first field is a builtin_interfaces/Time (Header or Clock)."""
    _require_little_endian(data)
    sec, nanosec = _TIME.unpack_from(data, ENCAPSULATION_SIZE)
    return sec * NS_PER_S + nanosec


def multiarray_data_start(data: bytes) -> int | None:
    """Offset of data[0] of a serialized std_msgs/Float64MultiArray (None: data is empty)."""
    _require_little_endian(data)
    pos = ENCAPSULATION_SIZE
    (n_dims,) = _U32.unpack_from(data, pos)
    pos += 4
    for _ in range(n_dims):
        (label_len,) = _U32.unpack_from(data, pos)
        pos += 4 + label_len
        pos += -(pos - ENCAPSULATION_SIZE) % 4
        pos += 8
    pos += 4
    (n_data,) = _U32.unpack_from(data, pos)
    pos += 4
    pos += -(pos - ENCAPSULATION_SIZE) % 8
    return pos if n_data and pos + 8 <= len(data) else None


def marker_array_time_ns(data: bytes) -> Optional[int]:
    """Stamp of the first marker of a serialized MarkerArray (None when it is empty). A sequence
    length comes first, so leading_time_ns would misread it."""
    (count,) = _U32.unpack_from(data, ENCAPSULATION_SIZE)
    if count == 0:
        return None
    first = ENCAPSULATION_SIZE + 4
    return leading_time_ns(data[:ENCAPSULATION_SIZE] + data[first:first + _TIME.size])


def stamp_reader(type_name: str, tick_period_ns: int) -> Callable[[bytes], Optional[int]]:
    """A function serialized message -> sim-time stamp in ns (or None) for 'pkg/msg/Type':

    - std_msgs/Float64MultiArray: the tick in the leading padding, times the tick period
    - visualization_msgs/MarkerArray: the header stamp of its first marker; an empty array has none
    - every other type of the graph (JointState, WrenchStamped, Clock): its leading builtin_interfaces/Time
    """
    if type_name == "std_msgs/msg/Float64MultiArray":
        # the layout before data[0] is the same in every message of a topic: remember the last one
        # seen (its bytes and where data[0] is), so a message with the same bytes there is read at once
        last = [b"\x00", 0]

        def from_padding(data: bytes) -> Optional[int]:
            prefix, pos = last
            if pos and len(data) >= pos + 8 and data.startswith(prefix):
                return int(_F64.unpack_from(data, pos)[0]) * tick_period_ns
            found = multiarray_data_start(data)
            if found is None:
                return None
            last[0], last[1] = data[:found], found
            return int(_F64.unpack_from(data, found)[0]) * tick_period_ns
        return from_padding
    if type_name == "visualization_msgs/msg/MarkerArray":
        return marker_array_time_ns
    return leading_time_ns
