"""ZMP preview control on the cart-table model (Kajita et al., ICRA 2003) and the ZMP plan over
the footsteps.

Cart-table model (one horizontal axis; x and y are independent and identical): the mass centre c
moves at a constant height z_c, the input is its jerk u, sampled at dt:

    x_{k+1} = A x_k + B u_k,    x = (c, c', c''),    p_k = C x_k = c_k - (z_c / g) c''_k

A = [[1, dt, dt^2/2], [0, 1, dt], [0, 0, 1]], B = (dt^3/6, dt^2/2, dt), p the zero-moment point
(ZMP) of the model. Minimising sum_k Q (p_ref_k - p_k)^2 + R u_k^2 with the reference known N
samples ahead gives (the discrete Riccati solution P of (A, B, C'QC, R))

    u_k = -K x_k + sum_{j=1..N} f_j p_ref_{k+j}
    K = (R + B'PB)^-1 B'PA,   f_j = (R + B'PB)^-1 B' (A - BK)'^(j-1) C'Q

(Kajita 2003 eqs. 6-8 without the integrator; with the full future plan in the preview window the
tracking error stays small, see test_gait_preview.py). The gains are computed once.

ZMP plan (docs/contact.md, "Single support and transitions"): per axis a piecewise curve of
time. In single support it rolls linearly under the stance foot from `zmp_heel` to `zmp_toe`
(fractions of d10, heel -> toe joint, along x; on the foot's line in y); in double support it
moves by sigma(s / s_settle) from the trailing foot's toe pad to the leading foot's `zmp_heel`
point, reaching it at s_settle = `ds_zmp_settle` of the phase and holding there, so that the
selector may end the phase a tick early or late without the load leaving the new stance foot.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg

from . import kernels


class CartTablePreview:
    """Gains of the LQ preview controller of one cart-table axis."""

    def __init__(self, z_c: float, g: float, dt: float, preview_time: float, q: float = 1.0,
                 r: float = 1e-6):
        self.dt = float(dt)
        self.z_c = float(z_c)
        self.g = float(g)
        self.N = int(round(preview_time / dt))
        A = np.array([[1.0, dt, 0.5 * dt * dt], [0.0, 1.0, dt], [0.0, 0.0, 1.0]])
        B = np.array([[dt ** 3 / 6.0], [0.5 * dt * dt], [dt]])
        C = np.array([[1.0, 0.0, -self.z_c / self.g]])
        P = scipy.linalg.solve_discrete_are(A, B, q * C.T @ C, np.array([[r]]))
        S = float(r + (B.T @ P @ B)[0, 0])
        self.K = (B.T @ P @ A)[0] / S
        Ac = A - B @ self.K[None, :]
        f = np.empty(self.N)
        X = C.T * q                          # (A - BK)'^(j-1) C'Q
        for j in range(self.N):
            f[j] = (B.T @ X)[0, 0] / S
            X = Ac.T @ X
        # the gains beyond the window, for a plan that holds its last sample (decision): without
        # them sum f < K_1 and the cart settles short of a constant reference by the truncated
        # tail (0.75 % of the distance from the origin at N = 1.6 s, 1 cm after 1.5 m)
        f[-1] += self.K[0] - f.sum()
        self.f = f
        self.A, self.B, self.C = A, np.ascontiguousarray(B[:, 0]), C[0]
        self.Ac = np.ascontiguousarray(A - np.outer(self.B, self.K))      # the closed loop

    def zmp(self, x: np.ndarray) -> np.ndarray:
        """p = C x for states (..., 3)."""
        return np.asarray(x) @ self.C

    def run(self, x0: np.ndarray, plan: np.ndarray, steps: int) -> np.ndarray:
        """States (steps + 1, 3, m) from x0 (3, m) (m axes at once) under the preview control
        over `plan` (steps + N, m): plan[k] is p_ref at sample k (k = 0 the current one); the
        last N samples of the plan only serve the preview. The closed loop
        x_{k+1} = (A - B K) x_k + B sum_j f_j p_ref_{k+j} in one kernel call (kernels.preview_run)."""
        plan = np.asarray(plan, float)
        if plan.shape[0] < steps + self.N + 1:
            pad = np.repeat(plan[-1:], steps + self.N + 1 - plan.shape[0], axis=0)
            plan = np.concatenate([plan, pad])
        x0 = np.ascontiguousarray(x0, dtype=float)
        out = np.empty((steps + 1, 3, x0.shape[1]))
        kernels.preview_run(x0, np.ascontiguousarray(plan), self.f, self.Ac, self.B, int(steps), out)
        return out


def zmp_plan(times: np.ndarray, segments: list) -> np.ndarray:
    """ZMP (len(times), 2) of a plan given as segments (t_start, t_end, p_start (2,), p_end (2,),
    kind, settle): kind "linear" (single support) or "smooth" (double support, sigma over the first
    `settle` of the segment); before the first segment the plan holds its start, after the last one
    its end point (one kernel call, kernels.zmp_plan)."""
    times = np.ascontiguousarray(times, dtype=float)
    t0, t1, p0, p1, kind, settle = zip(*segments)
    out = np.empty((times.shape[0], 2))
    kernels.zmp_plan(times, np.array(t0, dtype=float), np.array(t1, dtype=float), np.array(p0, dtype=float),
                     np.array(p1, dtype=float), np.array([k == "linear" for k in kind]),
                     np.array(settle, dtype=float), out)
    return out


def nominal_segments(first_flat_heel, other_heel, t_start, phase_is_ds, zmp_start, p: dict,
                     steps: int = 6) -> list:
    """The ZMP plan from `t_start` (segments for zmp_plan): the current phase (DS: from
    `zmp_start` to the flat foot's heel point; SS: from `zmp_start` to the flat foot's toe point),
    then alternating SS / DS over footsteps `step_length` apart, the feet keeping their lateral
    positions (the swing heel keeps its lift-off y). `p`: t_ss, t_ds, step_length, d10, zmp_heel,
    zmp_toe (fractions of d10), ds_zmp_settle."""
    d10 = p["d10"]
    a, b = p["zmp_heel"] * d10, p["zmp_toe"] * d10
    foot = np.array(first_flat_heel[:2], float)
    other_y = float(other_heel[1])
    segs = []
    t = float(t_start)
    if phase_is_ds:
        segs.append((t, t + p["t_ds"], np.array(zmp_start, float), foot + (a, 0.0), "smooth",
                     p["ds_zmp_settle"]))
        t += p["t_ds"]
        ss_start = foot + (a, 0.0)
    else:
        ss_start = np.array(zmp_start, float)
    for _ in range(steps):
        segs.append((t, t + p["t_ss"], ss_start, foot + (b, 0.0), "linear", 1.0))
        t += p["t_ss"]
        nxt = np.array([foot[0] + p["step_length"], other_y])
        other_y = foot[1]
        segs.append((t, t + p["t_ds"], foot + (b, 0.0), nxt + (a, 0.0), "smooth", p["ds_zmp_settle"]))
        t += p["t_ds"]
        foot = nxt
        ss_start = foot + (a, 0.0)
    return segs

