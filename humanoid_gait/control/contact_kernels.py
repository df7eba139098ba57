"""Compiled part of the double-support contact distribution (control/contact_distribution.py).

One call per double-support tick builds, at (q, qd) for the command u, everything the QP needs:
the weighted minimum-norm torques T_mn (3.135, the same elimination as
dynamics/jit_kernels._min_norm_torques), a W-orthonormal basis N of the torques that leave the
motion unchanged (A N = 0, N' W N = I), so every torque realising u is T = T_mn + N z, and the
ground wrenches on both feet as affine functions of z:

    w_i(z) = w0_i + Wz_i z     (i = 0 the flat foot, 1 the pivoting toe; 6-vectors (f, tau) of the
                                ground on the foot about its support rectangle's centre, in the
                                rectangle's frame: the wrench dynamics/contact.py checks)

and the contact rows G_i z <= h_i of both feet (G_i = C_i Wz_i, h_i = b_i - C_i w0_i) from the
constant coefficient matrices C_i, b_i of contact_distribution.cone_rows.

JIT only (numba, cached on disk); it is not part of the AOT module (kernel_backend.SOURCES), so a
process that runs it needs numba. Called with the argument tuples of solve.stage_kernel_args.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit

from ..dynamics.contact import pivot_on_sole
from ..dynamics.jit_kernels import (_column_scale, _norm1, _null_basis, _reflect, _upper_inverse_norm1_estimate,
                                    _upper_solve, body_points, frames, joint_moments, newton_euler,
                                    point_velocities, rates)

_OPTS = dict(cache=True, nogil=True, error_model="numpy")

_pivot_on_sole = njit(**_OPTS)(pivot_on_sole)       # the plant's support rule, compiled


@njit(**_OPTS)
def _householder_envelope(Mt, Bt):
    """Householder QR of M (m x r, given as its columns Mt (r, m)) applied to B (m x k, given as Bt
    (k, m)), in place: afterwards R[i, j] = Mt[j, i] (i <= j) and Bt holds the columns of Q'B. Q is
    never formed. Each column's nonzero rows are tracked as a range, so a reflector touches only
    the columns it meets and only its own rows: M (the reactions' columns of the Newton-Euler
    system) is sparse, a few rows per joint. Returns False when a column of R is exactly zero."""
    r, m = Mt.shape
    lo = np.empty(r, dtype=np.int64)
    hi = np.empty(r, dtype=np.int64)
    for k in range(r):
        lo[k], hi[k] = m, -1
        for i in range(m):
            if Mt[k, i] != 0.0:
                if lo[k] == m:
                    lo[k] = i
                hi[k] = i
    for j in range(r):
        x = Mt[j]
        top = max(hi[j], j)
        s = 0.0
        for i in range(j, top + 1):
            s += x[i] * x[i]
        if s == 0.0:
            return False
        alpha = -math.copysign(math.sqrt(s), x[j])
        v0 = x[j] - alpha
        vv = s - x[j] * x[j] + v0 * v0            # |v|^2, v = (v0, x[j+1..top])
        x[j] = alpha
        if vv == 0.0:
            continue
        for k in range(j + 1, r):
            if hi[k] < j or lo[k] > top:
                continue
            _reflect(x, v0, vv, j, top, Mt[k])
            lo[k] = min(lo[k], j)
            hi[k] = max(hi[k], top)
        for k in range(Bt.shape[0]):
            _reflect(x, v0, vv, j, top, Bt[k])
    return True


@njit(**_OPTS)
def _wrenches(R, Pos, reactions, torques, moments_args, ground_args, flat_centre, toe_cx, with_weight):
    """(2, 6) ground wrenches (f, tau) on the flat foot and the pivoting toe about their rectangle
    centres, in the rectangles' frames, for the reactions and torques given (linear in both; the
    foot's weight enters only `with_weight`)."""
    n = Pos.shape[0] - 1
    (n_joints, con_joint, con_body, con_axis, con_col, act_joint, act_torque, act_body,
     act_axis) = moments_args
    ankle, ankle_point, foot_com, foot_mg, toe = ground_args
    M = joint_moments(R, n, reactions, torques, n_joints, con_joint, con_body, con_axis, con_col,
                      act_joint, act_torque, act_body, act_axis)
    out = np.zeros((2, 6))
    mg = foot_mg if with_weight else 0.0
    o = Pos[ankle_point]
    g = np.empty(3)
    for a in range(3):                 # the welded foot is chain body 0
        g[a] = Pos[0, a] + R[0, a, 0] * foot_com[0] + R[0, a, 1] * foot_com[1] + R[0, a, 2] * foot_com[2]
    # flat foot: -F_ankle + weight, moment about the ankle point o (as jit_kernels.ground_wrenches)
    fx = -reactions[3 * ankle]
    fy = -reactions[3 * ankle + 1]
    fz = -reactions[3 * ankle + 2] + mg
    mx = -M[ankle, 0] + mg * (g[1] - o[1])
    my = -M[ankle, 1] - mg * (g[0] - o[0])
    mz = -M[ankle, 2]
    d0, d1, d2 = o[0] - flat_centre[0], o[1] - flat_centre[1], o[2] - flat_centre[2]
    # about the centre: m + (o - c) x f; the welded foot's frame is the earth frame (R[0] = I)
    out[0, 0], out[0, 1], out[0, 2] = fx, fy, fz
    out[0, 3] = mx + d1 * fz - d2 * fy
    out[0, 4] = my + d2 * fx - d0 * fz
    out[0, 5] = mz + d0 * fy - d1 * fx
    # pivoting toe (massless): minus the toe joint's wrench at the chain end Pos[n]
    hx, hy = R[n, 0, 0], R[n, 1, 0]
    hn = np.sqrt(hx * hx + hy * hy)
    c, s = hx / hn, hy / hn
    cx = Pos[n, 0] + toe_cx * c
    cy = Pos[n, 1] + toe_cx * s
    fx = -reactions[3 * toe]
    fy = -reactions[3 * toe + 1]
    fz = -reactions[3 * toe + 2]
    d0, d1, d2 = Pos[n, 0] - cx, Pos[n, 1] - cy, Pos[n, 2]
    mx = -M[toe, 0] + d1 * fz - d2 * fy
    my = -M[toe, 1] + d2 * fx - d0 * fz
    mz = -M[toe, 2] + d0 * fy - d1 * fx
    out[1, 0], out[1, 1], out[1, 2] = c * fx + s * fy, -s * fx + c * fy, fz
    out[1, 3], out[1, 4], out[1, 5] = c * mx + s * my, -s * mx + c * my, mz
    return out


@njit(**_OPTS)
def ds_problem(geo, ne, moments_args, ground_args, q, qd, root, gravity, rows, act, u, weights, rtol,
               flat_centre, toe_cx, o1_index, C_flat, b_flat, C_toe, b_toe):
    """The double-support distribution problem at (q, qd) for the command u (chain order).

    Returns (ok, T_mn (n,), N (n, 6), w0 (2, 6), Wz (2, 6, 6), G (m, 6), h (m,), o1 (x, xdot)),
    G z <= h the contact rows of both feet stacked (flat foot first). ok is False when Gamma_P
    is numerically rank deficient (zero roll, as in _min_norm_torques) or A loses rank: the
    caller falls back to the minimum-norm path."""
    forward, is_x, axes, offsets = geo
    R, Pos, W, O = frames(forward, is_x, axes, offsets, q, root)
    omega, v_joint, wdot, alpha_b = rates(W, O, qd)
    return _ds_problem_at(R, Pos, W, O, omega, v_joint, wdot, alpha_b, ne, moments_args, ground_args,
                          qd, gravity, rows, act, u, weights, rtol, flat_centre, toe_cx, o1_index, C_flat,
                          b_flat, C_toe, b_toe)


@njit(**_OPTS)
def _ds_problem_at(R, Pos, W, O, omega, v_joint, wdot, alpha_b, ne, moments_args, ground_args, qd,
                   gravity, rows, act, u, weights, rtol, flat_centre, toe_cx, o1_index, C_flat, b_flat,
                   C_toe, b_toe):
    """ds_problem at the chain's frames and rates (jit_kernels.frames, rates)."""
    (body, mass, com, inertia, n_cols, inc_body, inc_joint, inc_sign, inc_fcol, joint_point,
     con_joint, con_body, con_axis, con_col, act_joint, act_torque, act_body, act_axis, closed) = ne
    Gm, K, A12 = newton_euler(R, Pos, W, O, omega, v_joint, wdot, alpha_b, qd, gravity, body, mass,
                              com, inertia, n_cols, inc_body, inc_joint, inc_sign, inc_fcol,
                              joint_point, con_joint, con_body, con_axis, con_col, act_joint,
                              act_torque, act_body, act_axis, closed)
    n = act.shape[0]
    nz = 6
    m_rows = C_flat.shape[0] + C_toe.shape[0]
    bad = (False, np.zeros(n), np.zeros((n, nz)), np.zeros((2, 6)), np.zeros((2, 6, nz)),
           np.zeros((m_rows, nz)), np.zeros(m_rows), np.zeros(2))
    Gp = np.ascontiguousarray(Gm[:rows, n:])
    r = Gp.shape[1]
    A_T = np.empty((rows, n))
    rhs = np.empty(rows)
    for i in range(rows):
        acc = K[i]
        for j in range(n):
            acc -= Gm[i, j] * u[j]
            A_T[i, j] = A12[i, act[j]]
        rhs[i] = acc
    # reactions eliminated as in _min_norm_torques: QR of the column-scaled Gamma_P (Householder on
    # its sparse columns, Q applied to [A_T | rhs] instead of formed), its columns permuted so the
    # toe joint's reactions come last: a null direction changes the
    # toe's wrench through them alone (back substitution of the last rows), and the flat foot's by
    # the opposite (the total ground wrench is the motion's)
    (n_joints, con_joint, con_body, con_axis, con_col, act_joint, act_torque, act_body,
     act_axis) = moments_args
    toe = ground_args[4]
    n_tail = 3
    for i in range(con_joint.shape[0]):
        if con_joint[i] == toe:
            n_tail += 1
    tail = np.empty(n_tail, dtype=np.int64)
    tail[0], tail[1], tail[2] = 3 * toe, 3 * toe + 1, 3 * toe + 2
    t = 3
    for i in range(con_joint.shape[0]):
        if con_joint[i] == toe:
            tail[t] = con_col[i] - n
            t += 1
    perm = np.empty(r, dtype=np.int64)
    is_tail = np.zeros(r, dtype=np.bool_)
    for i in range(n_tail):
        is_tail[tail[i]] = True
    t = 0
    for j in range(r):
        if not is_tail[j]:
            perm[t] = j
            t += 1
    for i in range(n_tail):
        perm[r - n_tail + i] = tail[i]
    scale = _column_scale(Gp)
    Mt = np.empty((r, rows))                        # the permuted, scaled columns of Gamma_P
    for j in range(r):
        inv = 1.0 / scale[perm[j]]
        for i in range(rows):
            Mt[j, i] = Gp[i, perm[j]] * inv
    Bt = np.empty((n + 1, rows))                    # [A_T | rhs] by columns: Q' of them below
    for i in range(rows):
        for j in range(n):
            Bt[j, i] = A_T[i, j]
        Bt[n, i] = rhs[i]
    if not _householder_envelope(Mt, Bt):
        return bad
    Rr = np.zeros((r, r))
    for j in range(r):
        for i in range(j + 1):
            Rr[i, j] = Mt[j, i]
    if not 1.0 / (_norm1(Rr) * _upper_inverse_norm1_estimate(Rr)) > rtol:
        return bad
    k = rows - r
    A = np.empty((k, n))                            # the thesis's A (5 x n), A T = C: the rows of
    C = np.empty(k)                                 # Q'[A_T | rhs] below Gamma_P's range
    for i in range(k):
        for j in range(n):
            A[i, j] = Bt[j, r + i]
        C[i] = -Bt[n, r + i]
    winv = 1.0 / weights
    AWA = (A * winv) @ A.T
    lam_val, lam_vec = np.linalg.eigh(AWA)
    cut = lam_val.shape[0] * 2.220446049250313e-16 * max(abs(lam_val[0]), abs(lam_val[-1]))
    y = lam_vec.T @ C
    for i in range(k):
        y[i] = y[i] / lam_val[i] if abs(lam_val[i]) > cut else 0.0
    T_mn = winv * (A.T @ (lam_vec @ y))
    # W-orthonormal null space of A: N = W^-1/2 Z, Z orthonormal and orthogonal to (A W^-1/2)'
    ws = np.sqrt(winv)
    M2t = np.empty((k, n))
    for j in range(k):
        for i in range(n):
            M2t[j, i] = A[j, i] * ws[i]
    good, Z = _null_basis(M2t)
    if not good:
        return bad
    N = np.empty((n, nz))
    for i in range(n):
        for j in range(nz):
            N[i, j] = ws[i] * Z[i, j]
    # reactions of T_mn (with the motion's known terms): both feet's wrenches
    T12 = np.zeros(12)
    for j in range(n):
        T12[act[j]] = T_mn[j]
    b0 = np.empty(r)
    for i in range(r):
        acc = Bt[n, i]
        for j in range(n):
            acc += Bt[j, i] * T_mn[j]
        b0[i] = acc
    y0 = _upper_solve(Rr, b0, False)
    P0 = np.empty(r)
    for j in range(r):
        P0[perm[j]] = y0[j] / scale[perm[j]]
    w0 = _wrenches(R, Pos, P0, T12, moments_args, ground_args, flat_centre, toe_cx, True)
    # each null direction: the toe's reactions from the last n_tail rows of R, then its wrench
    hx, hy = R[n, 0, 0], R[n, 1, 0]
    hn = np.sqrt(hx * hx + hy * hy)
    ch, sh = hx / hn, hy / hn
    e0 = Pos[n, 0] + toe_cx * ch - flat_centre[0]          # toe centre - flat centre
    e1 = Pos[n, 1] + toe_cx * sh - flat_centre[1]
    e2 = -flat_centre[2]
    Rt = np.ascontiguousarray(Rr[r - n_tail:, r - n_tail:])
    Wz = np.empty((2, 6, nz))
    Pc = np.zeros(r)
    bt = np.empty(n_tail)
    for c in range(nz):
        for i in range(n_tail):                          # the tail rows of Q' A_T N[:, c]
            acc = 0.0
            for j in range(n):
                acc += Bt[j, r - n_tail + i] * N[j, c]
            bt[i] = acc
        yt = _upper_solve(Rt, bt, False)
        for i in range(n_tail):
            Pc[tail[i]] = yt[i] / scale[tail[i]]
        for j in range(n):
            T12[act[j]] = N[j, c]
        wc = _wrenches(R, Pos, Pc, T12, moments_args, ground_args, flat_centre, toe_cx, False)
        for a in range(6):
            Wz[1, a, c] = wc[1, a]
        # the flat foot: minus the toe's change, in the earth frame about the flat centre
        f0 = ch * wc[1, 0] - sh * wc[1, 1]
        f1 = sh * wc[1, 0] + ch * wc[1, 1]
        f2 = wc[1, 2]
        m0 = ch * wc[1, 3] - sh * wc[1, 4] + e1 * f2 - e2 * f1
        m1 = sh * wc[1, 3] + ch * wc[1, 4] + e2 * f0 - e0 * f2
        m2 = wc[1, 5] + e0 * f1 - e1 * f0
        Wz[0, 0, c], Wz[0, 1, c], Wz[0, 2, c] = -f0, -f1, -f2
        Wz[0, 3, c], Wz[0, 4, c], Wz[0, 5, c] = -m0, -m1, -m2
    # contact rows: C_i (w0_i + Wz_i z) <= b_i
    G = np.empty((m_rows, nz))
    h = np.empty(m_rows)
    off = 0
    for f in range(2):
        Cf = C_flat if f == 0 else C_toe
        bf = b_flat if f == 0 else b_toe
        for i in range(Cf.shape[0]):
            acc = bf[i]
            for a in range(6):
                acc -= Cf[i, a] * w0[f, a]
            h[off + i] = acc
            for c in range(nz):
                s = 0.0
                for a in range(6):
                    s += Cf[i, a] * Wz[f, a, c]
                G[off + i, c] = s
        off += Cf.shape[0]
    # O1 (the pelvis frame's origin) and its forward speed: the DS progress
    mo = np.array([o1_index])
    X = np.empty((1, 3))
    X[0] = Pos[o1_index]
    V = point_velocities(O, omega, v_joint, mo, X)
    o1 = np.array([Pos[o1_index, 0], V[0, 0]])
    return True, T_mn, N, w0, Wz, G, h, o1


@njit(**_OPTS)
def ds_qp(geo, ne, moments_args, ground_args, q, qd, root, gravity, rows, act, u, weights, rtol,
          flat_centre, o1_index, C_flat, b_flat, sole_cx, C_toe, b_toe, toe_cx, pivot_foot, heel_local,
          pivot_mode, heel_contact_height,
          entry_x, entry_share, exit_x, dt, rho, rate, exit_load, prev_lead, prev_trail):
    """ds_problem and the QP of contact_distribution in one call: min 1/2 z'Hz + g'z, G z <= h.

    The leading (flat) foot's share of the total normal force follows the ramp
    s = entry_share + (1 - entry_share) p, p the pelvis's progress at the next tick from the DS
    entry x to exit_x, clipped to [0, 1]; entry_x NaN: this tick is the entry (its x is used);
    entry_share < 0: start from the minimum-norm split. Rows after the contact rows: the rate
    bound against the previous tick's loads (NaN: none) and the trailing foot's funnel
    f_trail <= exit_load + rate * (ticks left after this one), so it leaves with at most
    exit_load. The pivoting foot (chain body pivot_foot) stands on its sole (rows C_flat, b_flat
    about sole_cx from the toe joint) or its toe pad (C_toe, b_toe about toe_cx): pivot_mode 1 and
    0 say which, 2 applies dynamics/contact.pivot_on_sole to its heel (heel_local in the foot's
    frame) at this state. Returns (ok, T_mn, N, H, g, G, h, n_contact_rows,
    load0 (2,), load_z (2, 6), entry_x, entry_share, progress, target, on_sole)."""
    forward, is_x, axes, offsets = geo
    R, Pos, W, O = frames(forward, is_x, axes, offsets, q, root)
    omega, v_joint, wdot, alpha_b = rates(W, O, qd)
    on_sole = pivot_mode == 1
    if pivot_mode == 2:
        mh = np.array([pivot_foot])
        X = body_points(R, Pos, mh, heel_local.reshape(1, 3))
        V = point_velocities(O, omega, v_joint, mh, X)
        on_sole = _pivot_on_sole(X[0, 2], V[0, 2], heel_contact_height)
    if on_sole:
        cx, Cp, bp = sole_cx, C_flat, b_flat
    else:
        cx, Cp, bp = toe_cx, C_toe, b_toe
    ok, T_mn, N, w0, Wz, Gc, hc, o1 = _ds_problem_at(R, Pos, W, O, omega, v_joint, wdot, alpha_b, ne,
                                                     moments_args, ground_args, qd, gravity, rows, act,
                                                     u, weights, rtol, flat_centre, cx, o1_index,
                                                     C_flat, b_flat, Cp, bp)
    nz = 6
    m0 = Gc.shape[0]
    load0 = np.array([w0[0, 2], w0[1, 2]])
    load_z = np.empty((2, nz))
    for f in range(2):
        for c in range(nz):
            load_z[f, c] = Wz[f, 2, c]
    H = np.eye(nz)
    g = np.zeros(nz)
    if not ok:
        return (False, T_mn, N, H, g, Gc, hc, m0, load0, load_z, entry_x, entry_share, 0.0, 0.0, on_sole)
    x, xd = o1[0], o1[1]
    total = load0[0] + load0[1]
    if np.isnan(entry_x):
        entry_x = x
    if entry_share < 0.0:
        entry_share = min(max(load0[0] / total, 0.0), 1.0)
    span = exit_x - entry_x
    if span <= 1e-9:
        progress = 1.0
    else:
        progress = min(max((x + xd * dt - entry_x) / span, 0.0), 1.0)
    target = (entry_share + (1.0 - entry_share) * progress) * total
    b = load0[0] - target                       # rho/2 (a'z + b)^2, a = load_z[0]
    for i in range(nz):
        g[i] = rho * b * load_z[0, i]
        for j in range(nz):
            H[i, j] += rho * load_z[0, i] * load_z[0, j]
    n_extra = (0 if np.isnan(prev_lead) else 2) + (0 if np.isnan(prev_trail) else 2) + (1 if xd > 1e-6 else 0)
    G = np.empty((m0 + n_extra, nz))
    h = np.empty(m0 + n_extra)
    G[:m0] = Gc
    h[:m0] = hc
    r = m0
    for f in range(2):
        prev = prev_lead if f == 0 else prev_trail
        if np.isnan(prev):
            continue
        for c in range(nz):
            G[r, c] = load_z[f, c]
            G[r + 1, c] = -load_z[f, c]
        h[r] = prev + rate - load0[f]
        h[r + 1] = rate - prev + load0[f]
        r += 2
    if xd > 1e-6:                                # unload the trailing foot before the exit
        left = max(1.0, np.ceil((exit_x - x) / (xd * dt)))
        for c in range(nz):
            G[r, c] = load_z[1, c]
        h[r] = exit_load + rate * (left - 1.0) - load0[1]
    return (True, T_mn, N, H, g, G, h, m0, load0, load_z, entry_x, entry_share, progress, target, on_sole)


@njit(**_OPTS)
def elastic_problem(H, g, G, h, groups, n_cone_groups, rho1, rho2, priority, load_fraction):
    """The elastic problem of ContactDistribution._elastic over x = [s; z], s one slack per group:
    min 1/2 x'He x + ge'x, Ge x <= h, s >= 0 (the solver's simple bounds). Returns (He, ge, Ge, k)."""
    m, nz = G.shape
    k = 0
    for i in range(m):
        k = max(k, groups[i] + 1)
    n = k + nz
    He = np.zeros((n, n))
    ge = np.empty(n)
    for j in range(k):
        p = 1.0 if j < n_cone_groups else priority
        He[j, j] = rho2 * p
        ge[j] = rho1 * p
    for a in range(nz):
        ge[k + a] = load_fraction * g[a]
        for b in range(nz):
            He[k + a, k + b] = load_fraction * H[a, b] + ((1.0 - load_fraction) if a == b else 0.0)
    Ge = np.zeros((m, n))
    for i in range(m):
        Ge[i, groups[i]] = -1.0
        for a in range(nz):
            Ge[i, k + a] = G[i, a]
    return He, ge, Ge, k
