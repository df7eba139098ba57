"""Reading a recorded run with `rosbags` (pure Python, independent of rclpy)."""
from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np


def read_messages(path: str | Path, topics: list[str] | None = None) -> dict[str, list]:
    """{topic: [(log_time_ns, decoded message), ...]} in log-time order."""
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list] = defaultdict(list)
    with AnyReader([Path(path)], default_typestore=get_typestore(Stores.ROS2_JAZZY)) as reader:
        conns = [c for c in reader.connections if topics is None or c.topic in topics]
        for conn, log_time, raw in reader.messages(connections=conns):
            out[conn.topic].append((log_time, reader.deserialize(raw, conn.msgtype)))
    return dict(out)


def array_payload(msg) -> tuple[int, float, np.ndarray, tuple[tuple[str, ...], ...]]:
    """(tick, t, payload shaped by the layout, labels per dim) of a decoded Float64MultiArray."""
    data = np.asarray(msg.data, dtype=np.float64)
    shape = tuple(int(d.size) for d in msg.layout.dim)
    payload = data[msg.layout.data_offset:]
    labels = tuple(tuple(d.label.split(",")) for d in msg.layout.dim)
    return int(data[0]), float(data[1]), payload.reshape(shape) if shape else payload, labels


def joint_positions(messages) -> tuple[np.ndarray, np.ndarray]:
    """(stamps in ns, q per tick) from decoded JointState messages."""
    stamps = np.array([m.header.stamp.sec * 1_000_000_000 + m.header.stamp.nanosec for _, m in messages])
    return stamps, np.array([np.asarray(m.position, dtype=np.float64) for _, m in messages])
