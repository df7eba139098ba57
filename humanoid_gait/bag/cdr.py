"""Reading the stamp out of serialized (CDR) messages without deserializing them.

Every data message of a run carries its tick: stamped types (JointState, WrenchStamped, Clock) in
their first field (builtin_interfaces/Time), Float64MultiArray in its leading padding elements
(see humanoid_gait.nodes.contract). The recorder uses this to log each message at its sim time.
"""
from __future__ import annotations

import struct

_TIME = struct.Struct("<iI")
_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")
ENCAPSULATION = 4  # CDR encapsulation header (representation id + options)


def _require_little_endian(cdr: bytes) -> None:
    if cdr[1] not in (0x01, 0x03):     # CDR_LE / PL_CDR_LE
        raise ValueError("only little-endian CDR is supported")


def leading_time_ns(cdr: bytes) -> int:
    """Stamp of a message whose first field is a builtin_interfaces/Time (Header or Clock)."""
    _require_little_endian(cdr)
    sec, nanosec = _TIME.unpack_from(cdr, ENCAPSULATION)
    return sec * 1_000_000_000 + nanosec


def multiarray_data_start(cdr: bytes) -> int | None:
    """Offset of data[0] of a serialized std_msgs/Float64MultiArray (None: data is empty)."""
    _require_little_endian(cdr)
    pos = ENCAPSULATION
    (n_dims,) = _U32.unpack_from(cdr, pos)
    pos += 4
    for _ in range(n_dims):
        (label_len,) = _U32.unpack_from(cdr, pos)
        pos += 4 + label_len
        pos += -(pos - ENCAPSULATION) % 4
        pos += 8
    pos += 4
    (n_data,) = _U32.unpack_from(cdr, pos)
    pos += 4
    pos += -(pos - ENCAPSULATION) % 8
    return pos if n_data and pos + 8 <= len(cdr) else None


def multiarray_padding(cdr: bytes, count: int = 2) -> tuple[float, ...]:
    """The first `count` data elements of a std_msgs/Float64MultiArray."""
    _require_little_endian(cdr)
    pos = ENCAPSULATION
    (n_dims,) = _U32.unpack_from(cdr, pos)
    pos += 4
    for _ in range(n_dims):
        (label_len,) = _U32.unpack_from(cdr, pos)
        pos += 4 + label_len                       # string bytes include the NUL
        pos += -(pos - ENCAPSULATION) % 4          # align for uint32
        pos += 8                                   # size, stride
    pos += 4                                       # data_offset
    (n_data,) = _U32.unpack_from(cdr, pos)
    pos += 4
    pos += -(pos - ENCAPSULATION) % 8              # align for float64
    count = min(count, n_data)
    return struct.unpack_from(f"<{count}d", cdr, pos)
