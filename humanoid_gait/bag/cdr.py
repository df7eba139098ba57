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
