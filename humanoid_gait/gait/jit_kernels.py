"""Compiled inner loops of the gait's references (numba, cached on disk; see dynamics/kernels.py):
the cart-table preview run and the ZMP plan of gait/preview.py, which re-plans at every phase switch,
and the preview references' evaluation each tick (gait/zmp_reference.py), on the swing path's
functions of gait/swing.py compiled from their Python definitions."""
from __future__ import annotations

import numpy as np
from numba import njit

from ..dynamics.jit_kernels import compile_scalar
from . import swing

_OPTS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")

_smoothstep = compile_scalar(swing.smoothstep)      # sigma and its derivative
_rise = compile_scalar(swing.rise, smoothstep=_smoothstep)
_reach = compile_scalar(swing.reach, smoothstep=_smoothstep)
_pivot_heel_rise = compile_scalar(swing.pivot_heel_rise, smoothstep=_smoothstep)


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
        # i = searchsorted(t1, t, "right") clipped to the last segment, found from the previous
        # sample's (one step for ascending times, which the re-plan passes)
        while i < n_seg - 1 and t1[i] <= t:
            i += 1
        while i > 0 and t1[i - 1] > t:
            i -= 1
        s = min(max((t - t0[i]) / (t1[i] - t0[i]), 0.0), 1.0)
        w = s if linear[i] else _smoothstep(min(max(s / settle[i], 0.0), 1.0))[0]
        if t >= t1[n_seg - 1]:
            w = 1.0
        out[k, 0] = p0[i, 0] + w * (p1[i, 0] - p0[i, 0])
        out[k, 1] = p0[i, 1] + w * (p1[i, 1] - p0[i, 1])


@njit(**_OPTS)
def ds_reference(traj, k, o1_height, tp, t_ds, heel_rise_delay, heel_rise, z0, p, v):
    """Double support's references (PreviewReferenceGenerator.evaluate, DS_LABELS) into p, v (6,):
    the cart state traj[k] (x, y), O1 height, zero HAT tilt, and the pivoting heel, which rests
    until heel_rise_delay (its sole carries load only at rest: dynamics/contact.pivot_on_sole) and
    then rises from z0 by sigma to heel_rise at t_ds (tp: the time the reference is for)."""
    p[0], p[1], p[2], p[3], p[4] = traj[k, 0, 0], traj[k, 0, 1], o1_height, 0.0, 0.0
    v[0], v[1], v[2], v[3], v[4] = traj[k, 1, 0], traj[k, 1, 1], 0.0, 0.0, 0.0
    p[5], v[5] = _pivot_heel_rise(tp - heel_rise_delay, z0, heel_rise, t_ds - heel_rise_delay)


@njit(**_OPTS)
def ss_reference(traj, k, o1_height, tp, rate, h0, hv0, L, pitch0, rate0, ramp, H, depth, flat_by, p, v):
    """Single support's references (PreviewReferenceGenerator.evaluate, SS_LABELS) into p, v (10,):
    the cart state traj[k] (x, y), O1 height, zero HAT tilt, then the swing heel on its path
    (gait/swing.py) at s = tp rate from its lift-off position h0 and velocity hv0 (in d/ds) over the
    travel L, bump height H (swing_height / BUMP_MAX), landing depth `depth`, and the swing foot's pitch, from its
    lift-off value pitch0 and rate rate0 (d/ds) to flat by s = flat_by, and roll 0."""
    p[0], p[1], p[2], p[3], p[4] = traj[k, 0, 0], traj[k, 0, 1], o1_height, 0.0, 0.0
    v[0], v[1], v[2], v[3], v[4] = traj[k, 1, 0], traj[k, 1, 1], 0.0, 0.0, 0.0
    s_raw = tp * rate
    s = min(max(s_raw, 0.0), 1.0)
    ds_dt = rate if 0.0 <= s_raw < 1.0 else 0.0
    sig, dsig = _reach(s, ramp)
    R, dR = _rise(s)
    fade, dfade = s * (1 - R), (1 - R) - s * dR
    keep, dkeep = 1 - R, -dR
    bump, dbump = R * (1 - s) ** 4, dR * (1 - s) ** 4 - 4 * R * (1 - s) ** 3
    p[5] = h0[0] + L * sig + hv0[0] * fade
    p[6] = h0[1] + hv0[1] * fade
    p[7] = h0[2] * keep + hv0[2] * fade + H * bump - depth * sig
    v[5] = ds_dt * (L * dsig + hv0[0] * dfade)
    v[6] = ds_dt * (hv0[1] * dfade)
    v[7] = ds_dt * (h0[2] * dkeep + hv0[2] * dfade + H * dbump - depth * dsig)
    # the swing foot turns flat by s = flat_by and stays flat (it lands flat), from its lift-off
    # value and rate (in d/ds, so the foot's turning does not stop in one tick)
    sf = min(s / flat_by, 1.0)
    w, dw = _smoothstep(sf)
    dw = dw / flat_by if s < flat_by else 0.0
    base = pitch0 + rate0 * s
    p[8], p[9] = base * (1.0 - w), 0.0
    v[8], v[9] = ds_dt * (rate0 * (1.0 - w) - base * dw), 0.0


def warm() -> None:
    """Compile (or load from the cache) every kernel."""
    traj = np.zeros((3, 3, 2))
    ds_reference(traj, 1, 0.8, 0.05, 0.1, 0.02, 0.03, 0.0, np.empty(6), np.empty(6))
    ss_reference(traj, 1, 0.8, 0.05, 2.0, np.zeros(3), np.zeros(3), 0.4, 0.0, 0.0, 0.3, 0.06, 0.001, 0.5,
                 np.empty(10), np.empty(10))
    x0 = np.zeros((3, 2))
    plan = np.zeros((6, 2))
    preview_run(x0, plan, np.ones(3), np.eye(3), np.ones(3), 2, np.empty((3, 3, 2)))
    z = np.zeros(2)
    zmp_plan(np.arange(3.0), z, z + 1.0, np.zeros((2, 2)), np.ones((2, 2)), np.array([True, False]), z + 1.0,
             np.empty((3, 2)))
