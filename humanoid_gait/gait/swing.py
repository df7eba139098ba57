"""The controlled heel's path: the swing heel in single support, the pivot heel's rise in double support.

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

In double support the pivoting heel is lifted smoothly towards `heel_rise` within
`heel_rise_time`: z(tau) = z0 + (heel_rise - z0) sigma(tau / heel_rise_time).

Both paths take tau + Delta t (the time the reference is for, see gait/reference.py).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

RISE_END = 0.45     # s_r
REACH_END = 0.8     # s_x: the heel's forward travel is complete at this s (it then comes straight down)


def smoothstep(s):
    """sigma(s) and d sigma/ds."""
    return s ** 3 * (10 - 15 * s + 6 * s * s), 30 * s * s * (1 - s) ** 2


def rise(s):
    """R(s) = sigma(s / s_r) for s < s_r, else 1; and dR/ds."""
    if s >= RISE_END:
        return 1.0, 0.0
    sig, dsig = smoothstep(s / RISE_END)
    return sig, dsig / RISE_END


def reach(s: float, ramp: float):
    """Forward travel of the swing heel, a fraction of the step, and its d/ds: complete by
    s = REACH_END (the heel then comes straight down). Its speed rises by sigma over the first `ramp`
    of the travel, holds, and falls by sigma over the last `ramp`. The peak speed is 1 / (1 - ramp)
    times the mean, against 1.875 for sigma alone (ramp = 0.5), which swings the leg, and so the
    pelvis against the CoM, hardest. Zero speed and acceleration at both ends."""
    u = min(max(s / REACH_END, 0.0), 1.0)
    if u >= 1.0:
        return 1.0, 0.0
    a = min(max(ramp, 1e-6), 0.5)
    c = 1.0 / (1.0 - a)

    def ramp_area(v):                      # integral of sigma(t / a) dt from 0 to v (v <= a)
        w = v / a
        return a * w ** 4 * (2.5 - 3.0 * w + w * w)
    if u < a:
        x, v = c * ramp_area(u), c * smoothstep(u / a)[0]
    elif u <= 1.0 - a:
        x, v = c * (0.5 * a + (u - a)), c
    else:
        x, v = 1.0 - c * ramp_area(1.0 - u), c * smoothstep((1.0 - u) / a)[0]
    return x, v / REACH_END


def _bump_max():
    grid = np.linspace(0.0, 1.0, 2001)
    return max(rise(g)[0] * (1 - g) ** 4 for g in grid)


BUMP_MAX = _bump_max()
"""max over s of R(s) (1 - s)^4: H = swing_height / BUMP_MAX puts the path's peak at swing_height."""


@dataclass(frozen=True)
class SwingPath:
    """The single-support swing heel's path (module docstring), from the gait configuration."""

    speed: float             # v_ss [m/s]: the pelvis advance that parametrises the path
    step_length: float       # L [m]
    swing_height: float      # peak height [m]
    swing_advance: float     # pelvis advance over a swing [m] (s = 1)
    touchdown_depth: float   # delta [m]

    @classmethod
    def from_gait(cls, gait: dict) -> "SwingPath":
        return cls(float(gait["speed_ss"]), float(gait["step_length"]), float(gait["swing_height"]),
                   float(gait["swing_advance"]), float(gait["touchdown_depth"]))

    def at(self, tp: float, h0: list, lift_off_velocity: list) -> tuple:
        """(position, velocity) 3-tuples of the heel tp seconds into the swing; `h0` and
        `lift_off_velocity` are the heel's position and velocity at the phase's first tick."""
        v = self.speed
        rate = v / self.swing_advance                    # ds/dt
        hv0 = [c / rate for c in lift_off_velocity]      # lift-off velocity in d/ds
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
        return heel, heel_v


def pivot_heel_rise(tp: float, z0: float, heel_rise: float, heel_rise_time: float) -> tuple:
    """(z, dz/dt) of the double-support pivot heel tp seconds into the phase, from z0 at its start."""
    s_raw = tp / heel_rise_time
    s = min(max(s_raw, 0.0), 1.0)
    sig, dsig = smoothstep(s)
    heel_z = z0 + (heel_rise - z0) * sig
    heel_vz = (heel_rise - z0) * dsig / heel_rise_time if s_raw < 1.0 else 0.0
    return heel_z, heel_vz
