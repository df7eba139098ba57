"""Reference paths (section 4.2), desired at t + Delta t.

O1 and G1 move along straight lines parallel to x: O1 at `o1_height` above the ground, G1 a
distance c1 above it (HAT upright), both on the walking line y = 0, at `speed_ss` in single
and `speed_ds` in double support, starting each phase from the O1 position at its first tick.

In double support the pivoting heel is lifted smoothly towards `heel_rise` within
`heel_rise_time` (a low-weight push-off term of the OPC, see control/opc.py).

Decision: references start where the walker is and blend into the lines within
`speed_blend_time` T_b (by sigma below), not in one jump: the speed from the O1 speed at the
phase start to the phase's speed, O1's y and z from their start values to the line, and the
G1 - O1 offset from its start value to (0, 0, c1) (HAT upright). The thesis's 0.6 -> 0.2 m/s
step at every DS -> SS switch, and the HAT pitch double support leaves behind, otherwise ask
for one-tick accelerations of ~40 m/s^2 and ~100 rad/s^2 when the prediction range drops from
0.05 to 0.02 s. `speed_blend_time: 0` restores the thesis's steps.

The swing heel (single support) follows a path parametrised by the pelvis advance
u = v_ss * tau (eq. 4.3, tau the phase time), s = u / `swing_advance` in [0, 1]:

    x(s) = x0 + L sigma(s / s_x) + x0' s (1 - R(s))     sigma(s) = 10 s^3 - 15 s^4 + 6 s^5
    y(s) = y0 + y0' s (1 - R(s))                         R(s) = sigma(min(s / s_r, 1))
    z(s) = (z0 + z0' s)(1 - R(s)) + H R(s) (1 - s)^4 - delta sigma(s / s_x)

L = `step_length` (0.4 m), delta = `touchdown_depth`, (z0, z0') the heel's lift-off height and
velocity (in d/ds), s_r = 0.45; the forward travel completes by s_x = 0.8 and the heel then
comes down almost vertically. The lift-off terms carry the heel's position and velocity
continuously out of double support and vanish by s_r; H is set so the path peaks at
`swing_height` (6 cm). After the peak the heel comes down like (1 - s)^4 and lands at
-delta with zero velocity: at the 1 mm contact threshold it moves at about 0.05 m/s
(soft touchdown). Every term has zero second derivative at s = 0 and s = 1.
The thesis's printed polynomials (4.1-4.5) are misprinted and are not used.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.names import KEY_POINTS, is_double_support, phase_id

I_O1 = KEY_POINTS.index("O1")
I_G1 = KEY_POINTS.index("G1")
HEEL = {0: KEY_POINTS.index("A11"), 1: KEY_POINTS.index("A11"),
        2: KEY_POINTS.index("A10"), 3: KEY_POINTS.index("A10")}   # swing/pivot heel per phase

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


def smoothstep(s):
    """sigma(s) and d sigma/ds."""
    return s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


def blended_advance(tau, v0, v1, T):
    """Distance and speed of a speed blend v0 -> v1 by sigma(tau / T) (T = 0: a step)."""
    if T <= 0.0:
        return v1 * tau, v1
    s = tau / T
    if s >= 1.0:
        return v0 * tau + (v1 - v0) * (T * 0.5 + (tau - T)), v1
    sig, _ = smoothstep(s)
    return v0 * tau + (v1 - v0) * T * (2.5 * s ** 4 - 3 * s ** 5 + s ** 6), v0 + (v1 - v0) * sig


RISE_END = 0.45
REACH_END = 0.8     # the heel's forward travel is complete at this s (it then comes straight down)


def rise(s):
    """R(s) = sigma(s / s_r) for s < s_r, else 1; and dR/ds."""
    if s >= RISE_END:
        return 1.0, 0.0
    sig, dsig = smoothstep(s / RISE_END)
    return sig, dsig / RISE_END


def _bump_max():
    grid = np.linspace(0.0, 1.0, 2001)
    return max(rise(g)[0] * (1 - g) ** 4 for g in grid)


BUMP_MAX = _bump_max()


class ReferenceGenerator:
    """Holds the phase start (time and key points) and returns the desired values each tick."""

    def __init__(self, gait: dict, opc: dict, c_hat: float):
        self.o1_height = float(gait["o1_height"])
        self.speed_ss = float(gait["speed_ss"])
        self.speed_ds = float(gait["speed_ds"])
        self.step_length = float(gait["step_length"])
        self.swing_height = float(gait["swing_height"])
        self.swing_advance = float(gait["swing_advance"])
        self.touchdown_depth = float(gait["touchdown_depth"])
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

    def desired_now(self, t: float) -> Reference:
        """The desired values at t itself (no prediction lead), for tracking errors."""
        dt = self.dt_ds if is_double_support(self.phase) else self.dt_ss
        return self.evaluate(float(t) - self.t0 - dt, self.phase, self.start, self.start_velocity)

    def evaluate(self, tau: float, phase: int, start: np.ndarray,
                 start_velocity: np.ndarray) -> Reference:
        """Pure: desired values tau seconds into `phase` that began at key points `start`
        moving with `start_velocity`."""
        ds = is_double_support(phase)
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
            s_raw = tp / self.heel_rise_time
            s = min(max(s_raw, 0.0), 1.0)
            sig, dsig = smoothstep(s)
            z0 = float(start[HEEL[phase], 2])
            heel_z = z0 + (self.heel_rise - z0) * sig
            heel_vz = (self.heel_rise - z0) * dsig / self.heel_rise_time if s_raw < 1.0 else 0.0
            return Reference(phase, DS_LABELS, np.array(o1 + g1 + (heel_z,)),
                             np.array(vel + vel_g1 + (heel_vz,)), dt)
        h0 = start[HEEL[phase]].tolist()
        rate = v / self.swing_advance                    # ds/dt
        hv0 = [c / rate for c in start_velocity[HEEL[phase]].tolist()]   # lift-off velocity in d/ds
        s_raw = v * tp / self.swing_advance
        s = min(max(s_raw, 0.0), 1.0)
        ds_dt = rate if 0.0 <= s_raw < 1.0 else 0.0
        sx = min(s / REACH_END, 1.0)
        sig, dsig = smoothstep(sx)
        dsig = dsig / REACH_END if s < REACH_END else 0.0
        R, dR = rise(s)
        fade, dfade = s * (1 - R), (1 - R) - s * dR       # velocity continuation, gone by s_r
        keep, dkeep = 1 - R, -dR
        H = self.swing_height / BUMP_MAX
        bump, dbump = R * (1 - s) ** 4, dR * (1 - s) ** 4 - 4 * R * (1 - s) ** 3
        d = self.touchdown_depth
        heel = (h0[0] + self.step_length * sig + hv0[0] * fade,
                h0[1] + hv0[1] * fade,
                h0[2] * keep + hv0[2] * fade + H * bump - d * sig)
        heel_v = (ds_dt * (self.step_length * dsig + hv0[0] * dfade),
                  ds_dt * (hv0[1] * dfade),
                  ds_dt * (h0[2] * dkeep + hv0[2] * dfade + H * dbump - d * dsig))
        return Reference(phase, SS_LABELS, np.array(o1 + heel + g1), np.array(vel + heel_v + vel_g1), dt)
