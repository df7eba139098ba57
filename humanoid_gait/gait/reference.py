"""Reference paths (section 4.2), desired at t + Delta t.

O1 and G1 move along straight lines parallel to x: O1 at `o1_height` above the ground, G1 a
distance c1 above it (HAT upright), both on the walking line y = 0, at `speed_ss` in single
and `speed_ds` in double support, starting each phase from the O1 position at its first tick.

In double support the pivoting heel is lifted towards `heel_rise` (a low-weight push-off term of
the OPC, see control/opc.py); the heel paths are in gait/swing.py.

Decision: references start where the walker is and blend into the lines within
`speed_blend_time` T_b (by sigma, gait/swing.smoothstep), not in one jump: the speed from the O1 speed at the
phase start to the phase's speed, O1's y and z from their start values to the line, and the
G1 - O1 offset from its start value to (0, 0, c1) (HAT upright). The thesis's 0.6 -> 0.2 m/s
step at every DS -> SS switch, and the HAT pitch double support leaves behind, otherwise ask
for one-tick accelerations of ~40 m/s^2 and ~100 rad/s^2 when the prediction range drops from
0.05 to 0.02 s. `speed_blend_time: 0` restores the thesis's steps.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.names import KEY_POINTS
from ..model.phases import Phase, phase_id
from .swing import SwingPath, pivot_heel_rise, smoothstep

I_O1 = KEY_POINTS.index("O1")
I_G1 = KEY_POINTS.index("G1")

SS_LABELS = tuple(f"{p}.{a}" for p in ("O1", "heel", "G1") for a in "xyz")
DS_LABELS = tuple(f"{p}.{a}" for p in ("O1", "G1") for a in "xyz") + ("heel.z",)


@dataclass(frozen=True)
class Reference:
    """Desired positions and velocities of the controlled points at t + Delta t."""

    phase: int
    labels: tuple
    p_des: np.ndarray
    v_des: np.ndarray
    dt: float                 # prediction range Delta t used


def blended_advance(tau, v0, v1, T):
    """Distance and speed of a speed blend v0 -> v1 by sigma(tau / T) (T = 0: a step)."""
    if T <= 0.0:
        return v1 * tau, v1
    s = tau / T
    if s >= 1.0:
        return v0 * tau + (v1 - v0) * (T * 0.5 + (tau - T)), v1
    sig, _ = smoothstep(s)
    return v0 * tau + (v1 - v0) * T * (2.5 * s ** 4 - 3 * s ** 5 + s ** 6), v0 + (v1 - v0) * sig


class ReferenceGenerator:
    """Holds the phase start (time and key points) and returns the desired values each tick."""

    def __init__(self, gait: dict, opc: dict, c_hat: float):
        self.o1_height = float(gait["o1_height"])
        self.speed_ss = float(gait["speed_ss"])
        self.speed_ds = float(gait["speed_ds"])
        self.swing = SwingPath.from_gait(gait)
        self.heel_rise = float(gait["heel_rise"])
        self.speed_blend_time = float(gait["speed_blend_time"])
        self.heel_rise_time = float(gait["heel_rise_time"])
        self.dt_ss = float(opc["dt_ss"])
        self.dt_ds = float(opc["dt_ds"])
        self.c_hat = float(c_hat)
        self.phase = None
        self.t0 = 0.0
        self.start = None
        self.start_velocity = None

    def reset(self):
        self.phase = None

    def update(self, t: float, phase, points: np.ndarray, velocities: np.ndarray) -> Reference:
        """Desired values for tick time t; `points`/`velocities` are the (6, 3) key points and
        their velocities at this tick (the first tick of a phase fixes its start)."""
        ph = phase_id(phase)
        if ph != self.phase:
            self.phase, self.t0 = ph, float(t)
            self.start = np.array(points, dtype=float)
            self.start_velocity = np.array(velocities, dtype=float)
        return self.evaluate(float(t) - self.t0, ph, self.start, self.start_velocity)

    def evaluate(self, tau: float, phase: int, start: np.ndarray,
                 start_velocity: np.ndarray) -> Reference:
        """Pure: desired values tau seconds into `phase` that began at key points `start`
        moving with `start_velocity`."""
        ph = Phase.of(phase)
        ds = ph.double_support
        dt = self.dt_ds if ds else self.dt_ss
        v = self.speed_ds if ds else self.speed_ss
        tp = tau + dt
        o1x0, o1y0, o1z0 = start[I_O1].tolist()
        Tb = self.speed_blend_time
        adv, v_now = blended_advance(tp, float(start_velocity[I_O1, 0]), v, Tb)
        w, dw = (1.0, 0.0) if Tb <= 0.0 or tp >= Tb else smoothstep(tp / Tb)
        dw = dw / Tb if Tb > 0.0 and tp < Tb else 0.0
        # O1 on the line (0, 0, o1_height); G1 - O1 from its start value to (0, 0, c1)
        offx, offy, offz = (start[I_G1] - start[I_O1]).tolist()
        o1 = (o1x0 + adv, o1y0 + w * (0.0 - o1y0), o1z0 + w * (self.o1_height - o1z0))
        g1 = (o1[0] + offx + w * (0.0 - offx), o1[1] + offy + w * (0.0 - offy),
              o1[2] + offz + w * (self.c_hat - offz))
        vel = (v_now, dw * (0.0 - o1y0), dw * (self.o1_height - o1z0))
        vel_g1 = (vel[0] + dw * (0.0 - offx), vel[1] + dw * (0.0 - offy), vel[2] + dw * (self.c_hat - offz))
        if ds:
            heel_z, heel_vz = pivot_heel_rise(tp, float(start[ph.swing_heel, 2]), self.heel_rise,
                                              self.heel_rise_time)
            return Reference(phase, DS_LABELS, np.array(o1 + g1 + (heel_z,)),
                             np.array(vel + vel_g1 + (heel_vz,)), dt)
        heel, heel_v = self.swing.at(tp, start[ph.swing_heel].tolist(), start_velocity[ph.swing_heel].tolist())
        return Reference(phase, SS_LABELS, np.array(o1 + heel + g1), np.array(vel + heel_v + vel_g1), dt)
