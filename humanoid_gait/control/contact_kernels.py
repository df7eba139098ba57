"""Compiled part of the double-support contact distribution (control/contact_distribution.py).

One call per double-support tick builds, at (q, qd) for the command u, everything the QP needs:
the weighted minimum-norm torques T_mn (3.135), a W-orthonormal basis N of the torques that leave
the motion unchanged (A N = 0, N' W N = I), so every torque realising u is T = T_mn + N z, and the
ground wrenches on both feet as affine functions of z:

    w_i(z) = w0_i + Wz_i z     (i = 0 the flat foot, 1 the pivoting toe; 6-vectors (f, tau) of the
                                ground on the foot about its support rectangle's centre, in the
                                rectangle's frame: the wrench dynamics/contact.py checks)

and the contact rows G_i z <= h_i of both feet (G_i = C_i Wz_i, h_i = b_i - C_i w0_i) from the
constant coefficient matrices C_i, b_i of contact_distribution.cone_rows.

The family comes from the chain's structure rather than from an elimination of the whole system:
the double-support chain is serial (flat foot, shank, thigh, HAT, thigh, shank, pivoting foot, toe),
so once the toe joint's six unknowns y are fixed (force, constraint moments, torque), each body's six
Newton-Euler rows give the six unknowns of its joint nearer the flat foot. Every reaction and torque
is then affine in y (_toe_wrench_family), T = T0 + L y, and the weighted minimum norm over y is a
6 x 6 Cholesky. This is the same set as the thesis's A T = C (3.123-3.135) and gives the same
problem to ~1e-14, at about half the cost of the QR of Gamma_P.

JIT only (numba, cached on disk); it is not part of the AOT module (kernel_backend.SOURCES), so a
process that runs it needs numba. Called with the argument tuples of solve.stage_kernel_args.
"""
from __future__ import annotations

import numpy as np
from numba import njit

from ..dynamics.contact import pivot_on_sole
from ..dynamics.jit_kernels import (_motion_rows, _upper_solve, body_points, frames, joint_moments, newton_euler,
                                    point_velocities, rates)

_OPTS = dict(cache=True, nogil=True, error_model="numpy")

_pivot_on_sole = njit(**_OPTS)(pivot_on_sole)       # the plant's support rule, compiled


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
def _toe_wrench_family(Gm, K, A12, rows, act, u, order_rows, order_cols, free_cols):
    """Every reaction and torque that realises u, as affine functions of the toe joint's six
    unknowns (its force, constraint moments and torque): the Newton-Euler rows
    [Gamma_P | -A_T] [P; T] = K - Gamma_q u of the serial chain solved body by body from the
    welded toe to the flat foot, each body's 6 rows for the 6 unknowns of its joint nearer the
    flat foot (order_rows: each body's first row; order_cols: those unknowns, indices into
    x = [P; T]; free_cols: the toe joint's). Returns (ok, X (7, r + n)): X[0] at y = 0, X[1 + c]
    the change per unit y_c; ok False when a body's 6 x 6 block is singular (relative 1e-12)."""
    n = act.shape[0]
    r = Gm.shape[1] - n
    nx = r + n
    A_T, b = _motion_rows(Gm, K, A12, rows, act, u)
    Mx = np.empty((rows, nx))                      # [Gamma_P | -A_T]
    for i in range(rows):
        for j in range(r):
            Mx[i, j] = Gm[i, n + j]
        for j in range(n):
            Mx[i, r + j] = -A_T[i, j]
    nz = free_cols.shape[0]
    X = np.zeros((nz + 1, nx))
    for c in range(nz):
        X[1 + c, free_cols[c]] = 1.0
    Aug = np.empty((6, 6 + nz + 1))              # a body's block and its nz + 1 right-hand sides
    nonzero = np.empty(nx, dtype=np.int64)       # a row's nonzero columns: a body touches few unknowns
    for s in range(order_rows.shape[0]):
        r0 = order_rows[s]
        cols = order_cols[s]
        scale = 0.0
        for i in range(6):
            for j in range(6):
                Aug[i, j] = Mx[r0 + i, cols[j]]
                scale = max(scale, abs(Aug[i, j]))
            count = 0
            for j in range(nx):
                if Mx[r0 + i, j] != 0.0:
                    nonzero[count] = j
                    count += 1
            for k in range(nz + 1):
                acc = b[r0 + i] if k == 0 else 0.0
                xk = X[k]
                for t in range(count):
                    j = nonzero[t]
                    acc -= Mx[r0 + i, j] * xk[j]
                Aug[i, 6 + k] = acc
        # Gaussian elimination with partial pivoting on the 6 x 6 block
        for c in range(6):
            p = c
            for i in range(c + 1, 6):
                if abs(Aug[i, c]) > abs(Aug[p, c]):
                    p = i
            if not abs(Aug[p, c]) > 1e-12 * scale:
                return False, X
            if p != c:
                for j in range(c, 7 + nz):
                    Aug[c, j], Aug[p, j] = Aug[p, j], Aug[c, j]
            for i in range(c + 1, 6):
                f = Aug[i, c] / Aug[c, c]
                for j in range(c + 1, 7 + nz):
                    Aug[i, j] -= f * Aug[c, j]
        for k in range(nz + 1):
            for i in range(5, -1, -1):
                acc = Aug[i, 6 + k]
                for j in range(i + 1, 6):
                    acc -= Aug[i, j] * X[k, cols[j]]
                X[k, cols[i]] = acc / Aug[i, i]
    return True, X


@njit(**_OPTS)
def ds_problem(geo, ne, moments_args, ground_args, q, qd, root, gravity, rows, act, u, weights, rtol,
               flat_centre, toe_cx, o1_index, C_flat, b_flat, C_toe, b_toe, order_rows, order_cols, free_cols):
    """The double-support distribution problem at (q, qd) for the command u (chain order).

    Returns (ok, T_mn (n,), N (n, 6), w0 (2, 6), Wz (2, 6, 6), G (m, 6), h (m,), o1 (x, xdot)),
    G z <= h the contact rows of both feet stacked (flat foot first). ok is False when a body's
    block is singular or a direction of y changes no torque (L'WL singular relative to rtol: zero
    roll, where the yaw moment's split is indeterminate): the caller falls back to the
    minimum-norm path."""
    forward, is_x, axes, offsets = geo
    R, Pos, W, O = frames(forward, is_x, axes, offsets, q, root)
    omega, v_joint, wdot, alpha_b = rates(W, O, qd)
    return _ds_problem_at(R, Pos, W, O, omega, v_joint, wdot, alpha_b, ne, moments_args, ground_args,
                          qd, gravity, rows, act, u, weights, rtol, flat_centre, toe_cx, o1_index, C_flat,
                          b_flat, C_toe, b_toe, order_rows, order_cols, free_cols)


@njit(**_OPTS)
def _ds_problem_at(R, Pos, W, O, omega, v_joint, wdot, alpha_b, ne, moments_args, ground_args, qd,
                   gravity, rows, act, u, weights, rtol, flat_centre, toe_cx, o1_index, C_flat, b_flat,
                   C_toe, b_toe, order_rows, order_cols, free_cols):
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
    r = Gm.shape[1] - n
    ok, X = _toe_wrench_family(Gm, K, A12, rows, act, u, order_rows, order_cols, free_cols)
    if not ok:
        return bad
    # T = T0 + L y over the toe joint's six unknowns y; the weighted minimum norm and a
    # W-orthonormal basis: L'WL = Rc'Rc (Cholesky), y = y_mn + Rc^-1 z, N = L Rc^-1, N'WN = I
    T0 = X[0, r:].copy()
    L = np.ascontiguousarray(X[1:, r:].T)                 # (n, 6)
    H = np.zeros((nz, nz))
    g0 = np.zeros(nz)
    for a in range(nz):
        for i in range(n):
            wl = weights[i] * L[i, a]
            g0[a] += wl * T0[i]
            for c in range(nz):
                H[a, c] += wl * L[i, c]
    Rc = np.zeros((nz, nz))
    big = 0.0
    for a in range(nz):
        big = max(big, H[a, a])
    for j in range(nz):                                    # H = Rc'Rc
        d = H[j, j]
        for k in range(j):
            d -= Rc[k, j] * Rc[k, j]
        if not d > rtol * big:                             # a direction that changes no torque
            return bad                                     # (zero roll): the min-norm path decides
        Rc[j, j] = np.sqrt(d)
        for c in range(j + 1, nz):
            acc = H[j, c]
            for k in range(j):
                acc -= Rc[k, j] * Rc[k, c]
            Rc[j, c] = acc / Rc[j, j]
    y_mn = -_upper_solve(Rc, _upper_solve(Rc, g0, True), False)
    T_mn = T0 + L @ y_mn
    N = np.empty((n, nz))
    for i in range(n):                                     # N Rc = L, row by row
        N[i] = _upper_solve(Rc, L[i].copy(), True)
    # both feet's wrenches at T_mn (with the motion's known terms), and per toe unknown
    T12 = np.zeros(12)
    for j in range(n):
        T12[act[j]] = T_mn[j]
    P_mn = X[0, :r].copy()
    for c in range(nz):
        for i in range(r):
            P_mn[i] += X[1 + c, i] * y_mn[c]
    w0 = _wrenches(R, Pos, P_mn, T12, moments_args, ground_args, flat_centre, toe_cx, True)
    Wy = np.empty((2, 6, nz))
    for c in range(nz):
        for j in range(n):
            T12[act[j]] = L[j, c]
        wc = _wrenches(R, Pos, X[1 + c, :r].copy(), T12, moments_args, ground_args, flat_centre, toe_cx,
                       False)
        for f in range(2):
            for a in range(6):
                Wy[f, a, c] = wc[f, a]
    Wz = np.empty((2, 6, nz))                              # Wz Rc = Wy
    for f in range(2):
        for a in range(6):
            Wz[f, a] = _upper_solve(Rc, Wy[f, a].copy(), True)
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
          pivot_mode, heel_contact_height, order_rows, order_cols, free_cols,
          entry_x, entry_share, exit_x, dt, rho, rate, exit_load, prev_lead, prev_trail,
          T_mn_out, N_out, H_out, g_out, G_out, h_out, load0_out, load_z_out):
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
    frame) at this state. Writes T_mn (n), N (n, 6), H (6, 6), g (6), the rows G (m, 6), h (m) (the
    buffers have room for the most rows; m is returned), load0 (2) and load_z (2, 6) into the *_out
    arrays (arrays passed in cost less than arrays handed back) and returns (ok, m, n_contact_rows,
    entry_x, entry_share, progress, target, on_sole)."""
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
                                                     C_flat, b_flat, Cp, bp, order_rows, order_cols, free_cols)
    nz = 6
    m0 = Gc.shape[0]
    load0, load_z, H, g = load0_out, load_z_out, H_out, g_out
    load0[0], load0[1] = w0[0, 2], w0[1, 2]
    for f in range(2):
        for c in range(nz):
            load_z[f, c] = Wz[f, 2, c]
    H[:] = 0.0
    for i in range(nz):
        H[i, i] = 1.0
    g[:] = 0.0
    T_mn_out[:] = T_mn
    N_out[:] = N
    if not ok:
        return False, m0, m0, entry_x, entry_share, 0.0, 0.0, on_sole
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
    G, h = G_out, h_out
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
        r += 1
    return True, r, m0, entry_x, entry_share, progress, target, on_sole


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
