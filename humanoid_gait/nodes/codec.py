"""Message <-> core value conversions shared by the stage nodes (pure data, no physics)."""
from __future__ import annotations

import numpy as np
from sensor_msgs.msg import JointState

from . import contract as c


def joint_names() -> tuple[str, ...]:
    from humanoid_gait.model.names import JOINT_NAMES
    return JOINT_NAMES


def key_point_names() -> tuple[str, ...]:
    from humanoid_gait.model.names import KEY_POINTS
    return KEY_POINTS


def phase_codec() -> c.ArrayCodec:
    return c.ArrayCodec([("phase",)])


def key_points_codec() -> c.ArrayCodec:
    return c.ArrayCodec([key_point_names(), ("x", "y", "z")])


def key_point_states_codec() -> c.ArrayCodec:
    """Key points and their velocities: 2 x 6 x 3."""
    return c.ArrayCodec([("position", "velocity"), key_point_names(), ("x", "y", "z")])


def joint_vector_codec() -> c.ArrayCodec:
    return c.ArrayCodec([joint_names()])


def decode_phase(msg) -> tuple[int, float, int]:
    tick, t, payload, _ = c.decode_array(msg)
    return tick, t, int(payload.reshape(-1)[0])


class JointStateCodec:
    """JointState with the 12 joints theta2..theta13; one reused message object."""

    def __init__(self, tick_clock: c.TickClock):
        self.tick_clock = tick_clock
        self._msg = JointState()
        self._msg.name = list(joint_names())

    def encode(self, tick: int, position=None, velocity=None, effort=None) -> JointState:
        self.tick_clock.fill(self._msg.header.stamp, tick)
        self._msg.position = c._f64(position) if position is not None else c._f64([])
        self._msg.velocity = c._f64(velocity) if velocity is not None else c._f64([])
        self._msg.effort = c._f64(effort) if effort is not None else c._f64([])
        return self._msg

    def decode(self, msg: JointState) -> tuple[int, np.ndarray, np.ndarray]:
        """(tick, q, qd), q and qd in the core's joint order."""
        if tuple(msg.name) != tuple(self._msg.name):
            raise ValueError(f"unexpected joint names {list(msg.name)}")
        q = np.array(msg.position, dtype=np.float64)
        qd = np.array(msg.velocity, dtype=np.float64)
        return self.tick_clock.tick_of(msg.header.stamp), q, qd


class ReferenceCodec:
    """Reference as a 2 x n array: dim[0] "p_des,v_des", dim[1] the labels (they change with the
    phase: 9 in single, 6 in double support); header (tick, t, phase, dt = prediction range, s)."""

    def __init__(self):
        self._codecs: dict[tuple[str, ...], c.ArrayCodec] = {}

    def encode(self, tick: int, t: float, ref):
        labels = tuple(ref.labels)
        codec = self._codecs.get(labels)
        if codec is None:
            codec = self._codecs[labels] = c.ArrayCodec([("p_des", "v_des"), labels], extra_header=2)
        values = np.vstack([np.asarray(ref.p_des, float).ravel(), np.asarray(ref.v_des, float).ravel()])
        return codec.encode(tick, t, values, extra=(ref.phase, ref.dt))

    @staticmethod
    def decode(msg):
        """(tick, t, the core's Reference)."""
        tick, t, payload, labels = c.decode_array(msg)
        _, _, phase, dt = c.header_of(msg)
        return tick, t, make_reference(int(phase), labels[1], payload[0].copy(), payload[1].copy(), dt)


def make_reference(phase, labels, p_des, v_des, dt):
    """Rebuild the core's Reference value object."""
    from humanoid_gait.gait.reference import Reference
    return Reference(phase=phase, labels=tuple(labels), p_des=p_des, v_des=v_des, dt=dt)
