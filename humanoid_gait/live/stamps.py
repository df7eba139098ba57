"""The sim-time stamp (ns) of a serialized message of the graph, by message type, without
deserializing it (as humanoid_gait.bag.cdr does for the recorder).

- std_msgs/Float64MultiArray: the tick in the leading padding (contract HEADER), times the tick period
- visualization_msgs/MarkerArray: the header stamp of its first marker (a sequence length comes first,
  so `cdr.leading_time_ns` would misread it); an empty array has none
- every other type of the graph (JointState, WrenchStamped, Clock): its leading builtin_interfaces/Time
"""
from __future__ import annotations

import struct
from typing import Callable, Optional

from humanoid_gait.bag import cdr

_U32 = struct.Struct("<I")
_F64 = struct.Struct("<d")


def marker_array_time_ns(data: bytes) -> Optional[int]:
    """Stamp of the first marker of a serialized MarkerArray (None when it is empty)."""
    (count,) = _U32.unpack_from(data, cdr.ENCAPSULATION)
    if count == 0:
        return None
    return cdr.leading_time_ns(data[:cdr.ENCAPSULATION] + data[cdr.ENCAPSULATION + 4:cdr.ENCAPSULATION + 12])


def stamp_reader(type_name: str, tick_period_ns: int) -> Callable[[bytes], Optional[int]]:
    """A function serialized message -> sim-time stamp in ns (or None) for 'pkg/msg/Type'."""
    if type_name == "std_msgs/msg/Float64MultiArray":
        # the layout before data[0] is the same in every message of a topic: remember the last one
        # seen (its bytes and where data[0] is), so a message with the same bytes there is read at once
        last = [b"\x00", 0]

        def from_padding(data: bytes) -> Optional[int]:
            prefix, pos = last
            if pos and len(data) >= pos + 8 and data.startswith(prefix):
                return int(_F64.unpack_from(data, pos)[0]) * tick_period_ns
            found = cdr.multiarray_data_start(data)
            if found is None:
                return None
            last[0], last[1] = data[:found], found
            return int(_F64.unpack_from(data, found)[0]) * tick_period_ns
        return from_padding
    if type_name == "visualization_msgs/msg/MarkerArray":
        return marker_array_time_ns
    return cdr.leading_time_ns
