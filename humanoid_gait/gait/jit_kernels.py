"""Compiled inner loops of the gait's references (numba, cached on disk; see dynamics/kernels.py):
the cart-table preview run and the ZMP plan of gait/preview.py, which re-plans at every phase switch."""
from __future__ import annotations

import numpy as np
from numba import njit

from .swing import smoothstep

_OPTS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

_smoothstep = njit(**_OPTS)(smoothstep)       # sigma and its derivative (gait/swing.py), compiled


@njit(**_OPTS)
def preview_run(x0, plan, f, Ac, B, steps, out):
    """States out (steps + 1, 3, m) of the closed loop x_{k+1} = Ac x_k + B w_k from x0 (3, m), with
    the preview term w_k = sum_j f_j plan[k + 1 + j] (CartTablePreview.run; plan has >= steps + N rows)."""
    n_f = f.shape[0]
    col = np.empty(plan.shape[0])
    w = np.empty(steps)
    for a in range(x0.shape[1]):
        for r in range(plan.shape[0]):
            col[r] = plan[r, a]
        w[:] = 0.0
        for j in range(n_f):                 # over k innermost: independent sums, each still in j order
            fj = f[j]
            for k in range(steps):
                w[k] += fj * col[k + 1 + j]
        c0, c1, c2 = x0[0, a], x0[1, a], x0[2, a]
        out[0, 0, a], out[0, 1, a], out[0, 2, a] = c0, c1, c2
        for k in range(steps):
            n0 = Ac[0, 0] * c0 + Ac[0, 1] * c1 + Ac[0, 2] * c2 + B[0] * w[k]
            n1 = Ac[1, 0] * c0 + Ac[1, 1] * c1 + Ac[1, 2] * c2 + B[1] * w[k]
            n2 = Ac[2, 0] * c0 + Ac[2, 1] * c1 + Ac[2, 2] * c2 + B[2] * w[k]
            c0, c1, c2 = n0, n1, n2
            out[k + 1, 0, a], out[k + 1, 1, a], out[k + 1, 2, a] = c0, c1, c2


@njit(**_OPTS)
def zmp_plan(times, t0, t1, p0, p1, linear, settle, out):
    """ZMP out (len(times), 2) of the plan's segments (preview.zmp_plan, the definition: segment i from
    t0[i] to t1[i], p0[i] -> p1[i] (2,), linear[i] 1 (single support) or 0 (sigma over settle[i]))."""
    n_seg = t0.shape[0]
    i = 0
    for k in range(times.shape[0]):
        t = times[k]
        while i < n_seg - 1 and t1[i] <= t:        # searchsorted(t1, t, "right"); times ascend
            i += 1
        s = min(max((t - t0[i]) / (t1[i] - t0[i]), 0.0), 1.0)
        w = s if linear[i] else _smoothstep(min(max(s / settle[i], 0.0), 1.0))[0]
        if t >= t1[n_seg - 1]:
            w = 1.0
        out[k, 0] = p0[i, 0] + w * (p1[i, 0] - p0[i, 0])
        out[k, 1] = p0[i, 1] + w * (p1[i, 1] - p0[i, 1])


def warm() -> None:
    """Compile (or load from the cache) every kernel."""
    x0 = np.zeros((3, 2))
    plan = np.zeros((6, 2))
    preview_run(x0, plan, np.ones(3), np.eye(3), np.ones(3), 2, np.empty((3, 3, 2)))
    z = np.zeros(2)
    zmp_plan(np.arange(3.0), z, z + 1.0, np.zeros((2, 2)), np.ones((2, 2)), np.array([True, False]), z + 1.0,
             np.empty((3, 2)))
