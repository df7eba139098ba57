"""Compiled inner loops of the core (numba, cached on disk).

The formulation stays in kinematics.py / newton_euler.py / loop.py; this module holds only the
loops those files run every tick, written out over plain arrays so numba can compile them. A
tick calls each a few times; in numpy they were ~600 small array operations of ~1 us each.

Compiled code is cached beside this file (or in NUMBA_CACHE_DIR): the first process on a machine
compiles (a few seconds), every later one loads. `warm()` compiles ahead, e.g. before a bringup
starts its node processes.

Conventions of every kernel (see kinematics.py for the recursion):
  chain index i = 0..n: body i of the chain (0 = the welded root); joint i (0..n-1) moves body
  i + 1. R (n+1, 3, 3) body orientations, P (n+1, 3) frame origins, W (n, 3) signed joint axes,
  O (n, 3) joint points, omega (n+1, 3), v_joint (n, 3) joint-point velocities,
  wdot (n, 3) = (omega_{j-1} x w_j) thetad_j, alpha_b (n+1, 3) angular bias accelerations.
"""
from __future__ import annotations

import math
import types

import numpy as np
from numba import njit
from numba.extending import overload
from numba.np.linalg import _LAPACK, F_INT_nptype, get_blas_kind

from . import contact

_OPTS = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")


@njit(**_OPTS)
def _cross(a0, a1, a2, b0, b1, b2):
    return a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0


@njit(**_OPTS)
def _frames_into(forward, is_x, axes, offsets, q, root, R, P, W, O):
    """frames, written into R (n+1, 3, 3), P (n+1, 3), W (n, 3), O (n, 3)."""
    n = q.shape[0]
    for a in range(3):
        for b in range(3):
            R[0, a, b] = 1.0 if a == b else 0.0
        P[0, a] = root[a]
    for i in range(n):
        s = 1.0 if forward[i] else -1.0
        ang = s * q[i]
        c = math.cos(ang)
        sn = math.sin(ang)
        for a in range(3):
            r0, r1, r2 = R[i, a, 0], R[i, a, 1], R[i, a, 2]
            W[i, a] = s * (r0 * axes[i, 0] + r1 * axes[i, 1] + r2 * axes[i, 2])
            if is_x[i]:               # C_{i+1} = C_i exp(u~ ang), u = x
                R[i + 1, a, 0] = r0
                R[i + 1, a, 1] = r1 * c + r2 * sn
                R[i + 1, a, 2] = -r1 * sn + r2 * c
            else:                     # u = y
                R[i + 1, a, 0] = r0 * c - r2 * sn
                R[i + 1, a, 1] = r1
                R[i + 1, a, 2] = r0 * sn + r2 * c
        # forward steps: offset in the parent's (previous) frame; reversed: minus the offset
        # seen in the new body's frame
        f = i if forward[i] else i + 1
        for a in range(3):
            P[i + 1, a] = P[i, a] + s * (R[f, a, 0] * offsets[i, 0] + R[f, a, 1] * offsets[i, 1]
                                         + R[f, a, 2] * offsets[i, 2])
        for a in range(3):
            O[i, a] = P[i + 1, a] if forward[i] else P[i, a]


@njit(**_OPTS)
def frames(forward, is_x, axes, offsets, q, root):
    """Orientations, origins, world joint axes and joint points of the chain at q (3.2-3.4)."""
    n = q.shape[0]
    R = np.empty((n + 1, 3, 3))
    P = np.empty((n + 1, 3))
    W = np.empty((n, 3))
    O = np.empty((n, 3))
    _frames_into(forward, is_x, axes, offsets, q, root, R, P, W, O)
    return R, P, W, O


@njit(**_OPTS)
def _rates_into(W, O, qd, omega, v_joint, wdot, alpha_b):
    """rates, written into omega (n+1, 3), v_joint (n, 3), wdot (n, 3), alpha_b (n+1, 3)."""
    n = qd.shape[0]
    for a in range(3):
        omega[0, a] = 0.0
        alpha_b[0, a] = 0.0
        if n > 0:
            v_joint[0, a] = 0.0
    for i in range(n):
        w0, w1, w2 = W[i, 0] * qd[i], W[i, 1] * qd[i], W[i, 2] * qd[i]
        c0, c1, c2 = _cross(omega[i, 0], omega[i, 1], omega[i, 2], w0, w1, w2)
        wdot[i, 0], wdot[i, 1], wdot[i, 2] = c0, c1, c2
        omega[i + 1, 0] = omega[i, 0] + w0
        omega[i + 1, 1] = omega[i, 1] + w1
        omega[i + 1, 2] = omega[i, 2] + w2
        alpha_b[i + 1, 0] = alpha_b[i, 0] + c0
        alpha_b[i + 1, 1] = alpha_b[i, 1] + c1
        alpha_b[i + 1, 2] = alpha_b[i, 2] + c2
        if i > 0:
            v0, v1, v2 = _cross(omega[i, 0], omega[i, 1], omega[i, 2],
                                O[i, 0] - O[i - 1, 0], O[i, 1] - O[i - 1, 1], O[i, 2] - O[i - 1, 2])
            v_joint[i, 0] = v_joint[i - 1, 0] + v0
            v_joint[i, 1] = v_joint[i - 1, 1] + v1
            v_joint[i, 2] = v_joint[i - 1, 2] + v2


@njit(**_OPTS)
def rates(W, O, qd):
    """omega (3.5), joint-point velocities (3.6) and the bias terms of 3.7-3.9."""
    n = qd.shape[0]
    omega = np.zeros((n + 1, 3))
    v_joint = np.zeros((n, 3))
    wdot = np.empty((n, 3))
    alpha_b = np.zeros((n + 1, 3))
    _rates_into(W, O, qd, omega, v_joint, wdot, alpha_b)
    return omega, v_joint, wdot, alpha_b


@njit(**_OPTS)
def _point_velocities_into(O, omega, v_joint, m, X, V):
    for p in range(X.shape[0]):
        b = m[p]
        if b == 0:
            V[p, 0] = V[p, 1] = V[p, 2] = 0.0
            continue
        v0, v1, v2 = _cross(omega[b, 0], omega[b, 1], omega[b, 2],
                            X[p, 0] - O[b - 1, 0], X[p, 1] - O[b - 1, 1], X[p, 2] - O[b - 1, 2])
        V[p, 0] = v_joint[b - 1, 0] + v0
        V[p, 1] = v_joint[b - 1, 1] + v1
        V[p, 2] = v_joint[b - 1, 2] + v2


@njit(**_OPTS)
def point_velocities(O, omega, v_joint, m, X):
    """Velocities (P, 3) of the world points X (P, 3) fixed in chain bodies m (P,)."""
    V = np.empty((X.shape[0], 3))
    _point_velocities_into(O, omega, v_joint, m, X, V)
    return V


@njit(**_OPTS)
def _body_points_into(R, P, m, local, X):
    for p in range(m.shape[0]):
        b = m[p]
        for a in range(3):
            X[p, a] = P[b, a] + R[b, a, 0] * local[p, 0] + R[b, a, 1] * local[p, 1] + R[b, a, 2] * local[p, 2]


@njit(**_OPTS)
def body_points(R, P, m, local):
    """World positions (P, 3) of the body-frame points local (P, 3) of chain bodies m."""
    X = np.empty((m.shape[0], 3))
    _body_points_into(R, P, m, local, X)
    return X


@njit(**_OPTS)
def kinematics_with_points(forward, is_x, axes, offsets, q, qd, root, m, local,
                           R, P, W, O, omega, v_joint, wdot, alpha_b, X, V):
    """frames and rates at (q, qd), and the world positions X and velocities V of the body-frame
    points local of chain bodies m, in one call (the plant's kinematics and key points of a tick),
    written into the arrays given (shapes as frames, rates and body_points return): an array a
    kernel returns costs more to hand back than one the caller allocates."""
    _frames_into(forward, is_x, axes, offsets, q, root, R, P, W, O)
    _rates_into(W, O, qd, omega, v_joint, wdot, alpha_b)
    _body_points_into(R, P, m, local, X)
    _point_velocities_into(O, omega, v_joint, m, X, V)
    return 0


@njit(**_OPTS)
def _point_jacobians_into(J, W, O, m, X):
    for p in range(X.shape[0]):
        for j in range(m[p]):
            c0, c1, c2 = _cross(W[j, 0], W[j, 1], W[j, 2],
                                X[p, 0] - O[j, 0], X[p, 1] - O[j, 1], X[p, 2] - O[j, 2])
            J[p, 0, j] = c0
            J[p, 1, j] = c1
            J[p, 2, j] = c2


@njit(**_OPTS)
def point_jacobians(W, O, m, X):
    """Point Jacobians (P, 3, n): velocity of X[p] fixed in chain body m[p] = J[p] thetad."""
    J = np.zeros((X.shape[0], 3, W.shape[0]))
    _point_jacobians_into(J, W, O, m, X)
    return J


@njit(**_OPTS)
def point_biases(W, O, omega, v_joint, wdot, qd, m, X):
    """Accelerations (P, 3) of the points X fixed in bodies m at thetadd = 0 (3.8, 3.9):
    sum_j (omega_{j-1} x w_j) qd_j x (x - o_j) + qd_j w_j x (v_x - v_{o_j})."""
    V = point_velocities(O, omega, v_joint, m, X)
    B = np.zeros((X.shape[0], 3))
    for p in range(X.shape[0]):
        for j in range(m[p]):
            t0, t1, t2 = _cross(wdot[j, 0], wdot[j, 1], wdot[j, 2],
                                X[p, 0] - O[j, 0], X[p, 1] - O[j, 1], X[p, 2] - O[j, 2])
            u0, u1, u2 = _cross(W[j, 0], W[j, 1], W[j, 2], V[p, 0] - v_joint[j, 0],
                                V[p, 1] - v_joint[j, 1], V[p, 2] - v_joint[j, 2])
            B[p, 0] += t0 + qd[j] * u0
            B[p, 1] += t1 + qd[j] * u1
            B[p, 2] += t2 + qd[j] * u2
    return B


@njit(**_OPTS)
def newton_euler(R, P, W, O, omega, v_joint, wdot, alpha_b, qd, gravity,
                 body, mass, com, inertia, n_cols,
                 inc_body, inc_joint, inc_sign, inc_fcol,
                 joint_point, con_joint, con_body, con_axis, con_col,
                 act_joint, act_torque, act_body, act_axis, closed):
    """Gamma (rows, n + reactions), K (rows,), A_T (rows, 12) of 3.63, 3.64 and, when `closed`,
    the 6 loop rows (toe welded: its angular and linear accelerations vanish).

    Layout arrays (built once per chain, newton_euler._Layout): moving bodies (chain index, mass,
    body-frame com, principal inertia); incidences (moving-body row, joint, sign, first force
    column); joint points (chain index); reaction-moment constraints and actuated axes of each
    joint (joint, chain body, body-frame axis, and the column or torque index)."""
    n = qd.shape[0]
    nb = body.shape[0]
    rows = 6 * nb + (6 if closed else 0)
    G = np.zeros((rows, n_cols))
    K = np.zeros(rows)
    A = np.zeros((rows, 12))
    gpos = body_points(R, P, body, com)
    Jv = point_jacobians(W, O, body, gpos)
    a_bias = point_biases(W, O, omega, v_joint, wdot, qd, body, gpos)
    Iw = np.empty((3, 3))
    for ib in range(nb):
        b = body[ib]
        r0 = 6 * ib
        for a in range(3):            # R J R' (world inertia about the mass centre)
            for c in range(3):
                Iw[a, c] = (R[b, a, 0] * inertia[ib, 0] * R[b, c, 0] + R[b, a, 1] * inertia[ib, 1] * R[b, c, 1]
                            + R[b, a, 2] * inertia[ib, 2] * R[b, c, 2])
        for a in range(3):
            for j in range(n):
                G[r0 + a, j] = mass[ib] * Jv[ib, a, j]
            for j in range(b):       # Iw Jw: Jw's columns are W[j] for j < b
                G[r0 + 3 + a, j] = Iw[a, 0] * W[j, 0] + Iw[a, 1] * W[j, 1] + Iw[a, 2] * W[j, 2]
        K[r0] = mass[ib] * (0.0 - a_bias[ib, 0])
        K[r0 + 1] = mass[ib] * (0.0 - a_bias[ib, 1])
        K[r0 + 2] = mass[ib] * (-gravity - a_bias[ib, 2])
        w0, w1, w2 = omega[b, 0], omega[b, 1], omega[b, 2]
        h0 = Iw[0, 0] * w0 + Iw[0, 1] * w1 + Iw[0, 2] * w2
        h1 = Iw[1, 0] * w0 + Iw[1, 1] * w1 + Iw[1, 2] * w2
        h2 = Iw[2, 0] * w0 + Iw[2, 1] * w1 + Iw[2, 2] * w2
        g0, g1, g2 = _cross(w0, w1, w2, h0, h1, h2)
        for a in range(3):
            K[r0 + 3 + a] = -(Iw[a, 0] * alpha_b[b, 0] + Iw[a, 1] * alpha_b[b, 1]
                              + Iw[a, 2] * alpha_b[b, 2])
        K[r0 + 3] -= g0
        K[r0 + 4] -= g1
        K[r0 + 5] -= g2
    for e in range(inc_body.shape[0]):
        ib = inc_body[e]
        ij = inc_joint[e]
        s = inc_sign[e]
        r0 = 6 * ib
        fc = inc_fcol[e]
        jp = joint_point[ij]
        d0 = P[jp, 0] - gpos[ib, 0]
        d1 = P[jp, 1] - gpos[ib, 1]
        d2 = P[jp, 2] - gpos[ib, 2]
        for a in range(3):
            G[r0 + a, fc + a] = -s
        # -s skew(o_j - G_b)
        G[r0 + 3, fc + 1] = s * d2
        G[r0 + 3, fc + 2] = -s * d1
        G[r0 + 4, fc + 0] = -s * d2
        G[r0 + 4, fc + 2] = s * d0
        G[r0 + 5, fc + 0] = s * d1
        G[r0 + 5, fc + 1] = -s * d0
        for k in range(con_joint.shape[0]):
            if con_joint[k] == ij:
                cb = con_body[k]
                for a in range(3):
                    G[r0 + 3 + a, con_col[k]] = -s * (R[cb, a, 0] * con_axis[k, 0] + R[cb, a, 1] * con_axis[k, 1]
                                                     + R[cb, a, 2] * con_axis[k, 2])
        for k in range(act_joint.shape[0]):
            if act_joint[k] == ij:
                ab = act_body[k]
                for a in range(3):
                    A[r0 + 3 + a, act_torque[k]] += s * (R[ab, a, 0] * act_axis[k, 0] + R[ab, a, 1] * act_axis[k, 1]
                                                         + R[ab, a, 2] * act_axis[k, 2])
    if closed:
        r0 = 6 * nb
        end = np.array([n])
        x = np.empty((1, 3))
        x[0] = P[n]
        Jx = point_jacobians(W, O, end, x)
        bx = point_biases(W, O, omega, v_joint, wdot, qd, end, x)
        for a in range(3):
            for j in range(n):
                G[r0 + a, j] = W[j, a]
                G[r0 + 3 + a, j] = Jx[0, a, j]
            K[r0 + a] = -alpha_b[n, a]
            K[r0 + 3 + a] = -bx[0, a]
    return G, K, A


@njit(**_OPTS)
def joint_moments(R, n, reactions, torques, n_joints, con_joint, con_body, con_axis, con_col,
                  act_joint, act_torque, act_body, act_axis):
    """Full moment (n_joints, 3) the proximal body exerts at each joint: sum T_k a_k (actuated
    axes, world) + sum mu_i c_i (reaction-moment components)."""
    M = np.zeros((n_joints, 3))
    for k in range(act_joint.shape[0]):
        ab = act_body[k]
        t = torques[act_torque[k]]
        for a in range(3):
            M[act_joint[k], a] += t * (R[ab, a, 0] * act_axis[k, 0] + R[ab, a, 1] * act_axis[k, 1]
                                       + R[ab, a, 2] * act_axis[k, 2])
    for k in range(con_joint.shape[0]):
        cb = con_body[k]
        mu = reactions[con_col[k] - n]
        for a in range(3):
            M[con_joint[k], a] += mu * (R[cb, a, 0] * con_axis[k, 0] + R[cb, a, 1] * con_axis[k, 1]
                                        + R[cb, a, 2] * con_axis[k, 2])
    return M


@njit(**_OPTS)
def rotation_vector(R):
    """Axis-angle vector of a rotation matrix (log map), accurate near the identity."""
    c = 0.5 * (R[0, 0] + R[1, 1] + R[2, 2] - 1.0)
    c = min(max(c, -1.0), 1.0)
    angle = math.acos(c)
    v = np.empty(3)
    v[0] = 0.5 * (R[2, 1] - R[1, 2])
    v[1] = 0.5 * (R[0, 2] - R[2, 0])
    v[2] = 0.5 * (R[1, 0] - R[0, 1])
    if angle >= 1e-8:
        v *= angle / math.sin(angle)
    return v


@njit(**_OPTS)
def _closure(forward, is_x, axes, offsets, q, root, anchor):
    R, P, W, O = frames(forward, is_x, axes, offsets, q, root)
    n = q.shape[0]
    e = np.empty(6)
    e[:3] = rotation_vector(R[n])
    for a in range(3):
        e[3 + a] = P[n, a] - anchor[a]
    Phi = np.zeros((6, n))
    for j in range(n):
        c0, c1, c2 = _cross(W[j, 0], W[j, 1], W[j, 2],
                            P[n, 0] - O[j, 0], P[n, 1] - O[j, 1], P[n, 2] - O[j, 2])
        Phi[0, j], Phi[1, j], Phi[2, j] = W[j, 0], W[j, 1], W[j, 2]
        Phi[3, j], Phi[4, j], Phi[5, j] = c0, c1, c2
    return e, Phi


@njit(**_OPTS)
def _pinv(M, rtol):
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    out = np.zeros((M.shape[1], M.shape[0]))
    for k in range(s.shape[0]):
        if s[k] > rtol * s[0]:
            out += np.outer(Vt[k] / s[k], U[:, k])
    return out


@njit(**_OPTS)
def _gauss_newton_step(Phi, e, rtol):
    """Phi^+ e through the eigen-decomposition of the 6 x 6 Gram matrix Phi Phi' (a quarter of
    the SVD's cost); directions below rtol (or rounding) are left out. The rank decision only
    affects the step, not the fixed point, so it needs no SVD."""
    Gm = Phi @ Phi.T
    lam, V = np.linalg.eigh(Gm)
    cut = max(rtol * rtol, 1e-14) * lam[-1]
    y = V.T @ e
    for k in range(y.shape[0]):
        y[k] = y[k] / lam[k] if lam[k] > cut else 0.0
    return Phi.T @ (V @ y)


@njit(**_OPTS)
def _tangent_correction(Phi, r, rtol):
    """Phi^+ r. When Phi is well conditioned (sigma_min / sigma_max > 1e-5, so no singular value is
    near the cut-off rtol and squaring the condition costs at most ~1e-6 of a correction that is
    itself tiny) through the 6 x 6 Gram matrix; otherwise through the SVD with cut-off rtol."""
    lam, V = np.linalg.eigh(Phi @ Phi.T)
    if lam[0] > 1e-10 * lam[-1]:
        return Phi.T @ (V @ ((V.T @ r) / lam))
    return _pinv(Phi, rtol) @ r


@njit(**_OPTS)
def project_loop(forward, is_x, axes, offsets, q, qd, root, anchor, tol, rtol, max_iter):
    """Gauss-Newton projection of (q, qd) onto the closed loop (loop.project). Returns
    (q, qd, position error [m], orientation error [rad]) at the q returned; qd is projected on
    the tangent space at that q with the SVD pseudo-inverse (relative cut-off rtol)."""
    q = q.copy()
    e, Phi = _closure(forward, is_x, axes, offsets, q, root, anchor)
    for it in range(max_iter):
        if math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2) < tol and math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2) < tol:
            break
        q -= _gauss_newton_step(Phi, e, rtol)
        e, Phi = _closure(forward, is_x, axes, offsets, q, root, anchor)
    qd = qd - _tangent_correction(Phi, Phi @ qd, rtol)
    return (q, qd, math.sqrt(e[3] ** 2 + e[4] ** 2 + e[5] ** 2),
            math.sqrt(e[0] ** 2 + e[1] ** 2 + e[2] ** 2))


@njit(**_OPTS)
def _reflect(x, v0, vv, j, top, y):
    """y <- (I - 2 v v' / vv) y on rows j..top, v = (v0, x[j+1..top]) a Householder vector."""
    d = v0 * y[j]
    for i in range(j + 1, top + 1):
        d += x[i] * y[i]
    f = 2.0 * d / vv
    y[j] -= f * v0
    for i in range(j + 1, top + 1):
        y[i] -= f * x[i]


@njit(**_OPTS)
def _householder_rows(V):
    """Householder QR, in place, of M (n x k) given as its columns V (k, n): afterwards row j of V
    holds reflector j (entries j+1..n-1, with v0s[j]) and diag[j] = R[j, j], V[j, i] = R[i, j] for
    i < j. Returns (v0s, vvs, diag); vvs[j] = |v_j|^2 is 0 for a zero column (no reflection)."""
    k, n = V.shape
    v0s = np.empty(k)
    vvs = np.empty(k)
    diag = np.empty(k)
    for j in range(k):
        x = V[j]
        s = 0.0
        for i in range(j, n):
            s += x[i] * x[i]
        alpha = -math.copysign(math.sqrt(s), x[j])
        v0s[j] = x[j] - alpha
        vvs[j] = s - x[j] * x[j] + v0s[j] * v0s[j]
        diag[j] = alpha
        if vvs[j] == 0.0:
            continue
        for c in range(j + 1, k):
            _reflect(x, v0s[j], vvs[j], j, n - 1, V[c])
    return v0s, vvs, diag


@njit(**_OPTS)
def _apply_q(V, v0s, vvs, z):
    """z <- Q z, Q = H_0 ... H_{k-1} the reflectors of _householder_rows."""
    n = z.shape[0]
    for j in range(V.shape[0] - 1, -1, -1):
        if vvs[j] != 0.0:
            _reflect(V[j], v0s[j], vvs[j], j, n - 1, z)


@njit(**_OPTS)
def _full_rank(diag, rtol):
    """Whether every |R[j, j]| of a Householder QR is above rtol times the largest."""
    big = 0.0
    for j in range(diag.shape[0]):
        big = max(big, abs(diag[j]))
    for j in range(diag.shape[0]):
        if not abs(diag[j]) > rtol * big:
            return False
    return True


@njit(**_OPTS)
def _complement(V, v0s, vvs):
    """Z (n, n - k): the last n - k columns of Q = H_0 ... H_{k-1} (_householder_rows), an
    orthonormal basis of the vectors orthogonal to M's columns."""
    k, n = V.shape
    Z = np.zeros((n, n - k))
    z = np.empty(n)
    for c in range(n - k):               # Z[:, c] = Q e_{k+c}
        z[:] = 0.0
        z[k + c] = 1.0
        _apply_q(V, v0s, vvs, z)
        for i in range(n):
            Z[i, c] = z[i]
    return Z


@njit(**_OPTS)
def _column_scale(M):
    """Column 2-norms of M (1 for a zero column): the equilibration of the rank-revealing solves."""
    scale = np.empty(M.shape[1])
    for j in range(M.shape[1]):
        acc = 0.0
        for i in range(M.shape[0]):
            acc += M[i, j] * M[i, j]
        scale[j] = math.sqrt(acc) if acc > 0.0 else 1.0
    return scale


@njit(**_OPTS)
def _upper_solve(R, b, transposed):
    """x of R x = b (or R' x = b), R upper triangular."""
    r = R.shape[0]
    x = b.copy()
    if not transposed:
        for i in range(r - 1, -1, -1):
            acc = x[i]
            for k in range(i + 1, r):
                acc -= R[i, k] * x[k]
            x[i] = acc / R[i, i]
    else:
        for i in range(r):
            acc = x[i]
            for k in range(i):
                acc -= R[k, i] * x[k]
            x[i] = acc / R[i, i]
    return x


@njit(**_OPTS)
def _upper_inverse_norm1_estimate(R):
    """Hager's estimate of ||R^-1||_1 (R upper triangular), as _inverse_norm1_estimate."""
    r = R.shape[0]
    x = np.full(r, 1.0 / r)
    y = _upper_solve(R, x, False)
    est = np.abs(y).sum()
    for _ in range(4):
        xi = np.where(y >= 0.0, 1.0, -1.0)
        z = _upper_solve(R, xi, True)
        j = int(np.argmax(np.abs(z)))
        if abs(z[j]) <= z @ x:
            break
        x[:] = 0.0
        x[j] = 1.0
        y = _upper_solve(R, x, False)
        new = np.abs(y).sum()
        if new <= est:
            break
        est = new
    alt = np.empty(r)
    for i in range(r):
        alt[i] = (1.0 if i % 2 == 0 else -1.0) * (1.0 + i / max(r - 1, 1))
    return max(est, 2.0 * np.abs(_upper_solve(R, alt, False)).sum() / (3.0 * r))


@njit(**_OPTS)
def _norm1(M):
    """Matrix 1-norm (largest absolute column sum)."""
    best = 0.0
    for j in range(M.shape[1]):
        acc = 0.0
        for i in range(M.shape[0]):
            acc += abs(M[i, j])
        best = max(best, acc)
    return best


@njit(**_OPTS)
def _min_norm_torques(Gp, A_T, rhs, weights, rtol):
    """Double-support computed torque (3.123-3.135) with the reactions eliminated.

    Gp (rows, r) reaction columns of the Newton-Euler rows, A_T (rows, n) torque map,
    rhs = K - Gamma_q u. With U2 spanning the left null space of Gp (QR of the column-scaled
    Gp), A = U2' A_T and C = -U2' rhs (A T = C); T = W^-1 A' (A W^-1 A')^+ C, then the
    reactions solve Gp P = rhs + A_T T. Returns (ok, T, P, conditioning); ok is False (and the
    caller takes the SVD path) when Gp is numerically rank deficient (1-norm condition of
    its R, estimated, above 1/rtol)."""
    rows, r = Gp.shape
    n = A_T.shape[1]
    scale = _column_scale(Gp)
    M = np.zeros((rows, rows))          # Gp padded square: the reduced Q is then the full Q
    for i in range(rows):
        for j in range(r):
            M[i, j] = Gp[i, j] / scale[j]
    Q, R = np.linalg.qr(M)
    Rr = np.ascontiguousarray(R[:r, :r])
    for j in range(r):
        if R[j, j] == 0.0:
            return False, np.zeros(n), np.zeros(r), 0.0
    cond = 1.0 / (_norm1(Rr) * _upper_inverse_norm1_estimate(Rr))
    if not cond > rtol:
        return False, np.zeros(n), np.zeros(r), cond
    U2 = np.ascontiguousarray(Q[:, r:])
    A = U2.T @ A_T
    C = -(U2.T @ rhs)
    winv = 1.0 / weights
    AWA = (A * winv) @ A.T
    lam_val, lam_vec = np.linalg.eigh(AWA)        # (A W^-1 A')^+ C, symmetric pseudo-inverse
    cut = lam_val.shape[0] * 2.220446049250313e-16 * max(abs(lam_val[0]), abs(lam_val[-1]))
    y = lam_vec.T @ C
    for k in range(y.shape[0]):
        y[k] = y[k] / lam_val[k] if abs(lam_val[k]) > cut else 0.0
    T = winv * (A.T @ (lam_vec @ y))
    b = rhs + A_T @ T
    P = _upper_solve(Rr, np.ascontiguousarray(Q[:, :r]).T @ b, False) / scale
    return True, T, P, cond


@njit(**_OPTS)
def solve(M, b):
    """x of M x = b (LU, LAPACK gesv)."""
    return np.linalg.solve(M, b)


@njit(**_OPTS)
def direct_rhs(K, A, T):
    """K + A_T T."""
    return K + A @ T


@njit(**_OPTS)
def _solve_torques_and_reactions(A_T, Gp, rhs):
    """[T; P] of [-A_T | Gamma_P] [T; P] = rhs (single support: square, 3.118)."""
    rows = A_T.shape[0]
    n = A_T.shape[1]
    M = np.empty((rows, rows))
    M[:, :n] = -A_T
    M[:, n:] = Gp
    return np.linalg.solve(M, rhs)


@njit(**_OPTS)
def _motion_rows(G, K, A, rows, act, u):
    """(A_T (rows, n), rhs (rows,)) of the Newton-Euler rows at the command u: A_T the torque map
    over the chain's joints, rhs = K - Gamma_q u."""
    n = act.shape[0]
    A_T = np.empty((rows, n))
    rhs = np.empty(rows)
    for i in range(rows):
        acc = K[i]
        for j in range(n):
            acc -= G[i, j] * u[j]
            A_T[i, j] = A[i, act[j]]
        rhs[i] = acc
    return A_T, rhs


@njit(**_OPTS)
def inverse_from_system(G, K, A, rows, act, u, weights, rtol, closed):
    """Computed torque from an assembled system (solve.inverse_dynamics): rhs = K - Gamma_q u
    over the Newton-Euler rows; SS: [-A_T | Gamma_P][T; P] = rhs; DS: _min_norm_torques.
    Returns (ok, T over the chain's joints, P); ok False: DS with Gamma_P rank deficient."""
    n = act.shape[0]
    Gp = np.ascontiguousarray(G[:rows, n:])
    A_T, rhs = _motion_rows(G, K, A, rows, act, u)
    if not closed:
        y = _solve_torques_and_reactions(A_T, Gp, rhs)
        return True, y[:n].copy(), y[n:].copy()
    ok, T, P, _ = _min_norm_torques(Gp, A_T, rhs, weights, rtol)
    return ok, T, P


@njit(**_OPTS)
def _ground_wrench(fx, fy, fz, mx, my, mz, o):
    """force, moment about the centre of pressure and the CoP on z = 0 of a ground wrench given as
    force f and moment m about the point o."""
    ox, oy, oz = o[0], o[1], o[2]
    if abs(fz) < 1e-12:
        cx, cy = ox, oy
    else:
        cx = ox - (my + oz * fx) / fz
        cy = oy - (oz * fy - mx) / fz
    dx, dy, dz = ox - cx, oy - cy, oz
    out = np.empty(9)
    out[0], out[1], out[2] = fx, fy, fz
    out[3] = mx + dy * fz - dz * fy
    out[4] = my + dz * fx - dx * fz
    out[5] = mz + dx * fy - dy * fx
    out[6], out[7], out[8] = cx, cy, 0.0
    return out


@njit(**_OPTS)
def ground_wrenches(R, P, reactions, moments, ankle, ankle_point, foot_com, foot_mg, toe):
    """(2, 9) rows [force, moment about the CoP, CoP] of the ground on the welded foot (through its
    ankle `ankle` at chain body `ankle_point`, plus the foot's weight foot_mg) and, when toe >= 0,
    on the toe welded to the ground (massless: minus the toe joint's wrench at the chain end)."""
    out = np.zeros((2, 9))
    o = P[ankle_point]
    g = np.empty(3)
    for a in range(3):              # the foot's mass centre (the welded foot is chain body 0)
        g[a] = P[0, a] + R[0, a, 0] * foot_com[0] + R[0, a, 1] * foot_com[1] + R[0, a, 2] * foot_com[2]
    f = reactions[3 * ankle:3 * ankle + 3]
    m = moments[ankle]
    # -F + m g (up), -M - (G - o) x (0, 0, -m g)
    out[0] = _ground_wrench(-f[0], -f[1], -f[2] + foot_mg, -m[0] + foot_mg * (g[1] - o[1]),
                            -m[1] - foot_mg * (g[0] - o[0]), -m[2], o)
    if toe >= 0:
        n = P.shape[0] - 1
        f = reactions[3 * toe:3 * toe + 3]
        m = moments[toe]
        out[1] = _ground_wrench(-f[0], -f[1], -f[2], -m[0], -m[1], -m[2], P[n])
    return out


@njit(**_OPTS)
def mass_matrix(R, P, W, O, m, com, mass, inertia):
    """Joint-space mass matrix M (n, n) of a chain (impact.mass_matrix): the sum over its massive
    bodies m (B,) of mass J_v' J_v at their mass centres com (B, 3, body frame) and J_w' R I R' J_w,
    I = diag(inertia) (B, 3: the principal inertias, body frame); J_w's columns are the joint axes
    up to the body, J_v's the point Jacobian's (point_jacobians)."""
    n = W.shape[0]
    X = body_points(R, P, m, com)
    J = point_jacobians(W, O, m, X)
    M = np.zeros((n, n))
    Wb = np.empty((n, 3))                       # the joint axes in the body's frame: R' w_j
    for b in range(m.shape[0]):
        k = m[b]
        mb = mass[b]
        for j in range(k):
            for a in range(3):
                Wb[j, a] = R[k, 0, a] * W[j, 0] + R[k, 1, a] * W[j, 1] + R[k, 2, a] * W[j, 2]
        for i in range(k):
            for j in range(i, k):
                lin = J[b, 0, i] * J[b, 0, j] + J[b, 1, i] * J[b, 1, j] + J[b, 2, i] * J[b, 2, j]
                ang = (inertia[b, 0] * Wb[i, 0] * Wb[j, 0] + inertia[b, 1] * Wb[i, 1] * Wb[j, 1]
                       + inertia[b, 2] * Wb[i, 2] * Wb[j, 2])
                M[i, j] += mb * lin + ang
    for i in range(n):
        for j in range(i):
            M[i, j] = M[j, i]
    return M


def compile_scalar(fn, **calls):
    """A plain scalar function of the core compiled, the module functions it calls (`calls`) replaced
    by their compiled versions (compiled code cannot call a Python function): the formula keeps one
    definition, which Python calls too."""
    scope = dict(fn.__globals__, **calls)
    return njit(**_OPTS)(types.FunctionType(fn.__code__, scope, fn.__name__, fn.__defaults__, fn.__closure__))


# --- contact conditions (dynamics/contact.py is the definition) --------------------------------
_wrench_conditions = compile_scalar(contact.wrench_conditions, _yaw_bounds=compile_scalar(contact._yaw_bounds))
_rectangle_frame = compile_scalar(contact.rectangle_frame)
_wrench_at_centre = compile_scalar(contact.wrench_at_centre)


@njit(**_OPTS)
def contact_rows(R, P, bodies, heel_offsets, rectangles, rows_of, ground, mu, min_normal_force, out):
    """The recorded contact rows (2, len(contact.FIELDS)) of the feet in contact, into `out`: as
    contact.contact_rows(ContactModel.evaluate(...)), the same operations in the same order.

    Foot j (0 the flat foot, 1 the pivoting one; bodies[j] < 0: none) stands on the rectangle
    rectangles[j] = (centre x, X, Y) ahead of the point P[b] + heel_offsets[j] R[b][:, 2] of chain body
    b = bodies[j] along the body's x axis; ground[j] = (force, moment about the CoP, CoP) of the
    ground on it (world); its row is out[rows_of[j]]. Rows of no foot are NaN."""
    out[:] = np.nan
    for j in range(2):
        b = bodies[j]
        if b < 0:
            continue
        a = heel_offsets[j]
        cx, X, Y = rectangles[j, 0], rectangles[j, 1], rectangles[j, 2]
        # the rectangle's centre (z = 0) ahead of the point P[b] + a R[b][:, 2] (the heel, or the toe joint)
        k0, k1, c, s = _rectangle_frame(P[b, 0] + R[b, 0, 2] * a, P[b, 1] + R[b, 1, 2] * a, R[b, 0, 0], R[b, 1, 0],
                                        cx)
        p0, p1, p2 = ground[j, 6], ground[j, 7], ground[j, 8]
        fx, fy, fz, tx, ty, tz = _wrench_at_centre(k0, k1, 0.0, c, s, ground[j, 0], ground[j, 1], ground[j, 2],
                                                   ground[j, 3], ground[j, 4], ground[j, 5], p0, p1, p2)
        margin, friction, yaw, _, _, code = _wrench_conditions(fx, fy, fz, tx, ty, tz, X, Y, mu, min_normal_force)
        row = out[rows_of[j]]
        row[0], row[1], row[2], row[3], row[4], row[5] = fz, p0, p1, margin, friction, yaw
        row[6], row[7], row[8], row[9], row[10], row[11] = float(code), k0, k1, math.atan2(s, c), X, Y


# --- LU with a condition estimate (the double-support direct solve) ----------------------------
def _getrf(a, ipiv):
    """LAPACK getrf on the Fortran-ordered square `a` in place (overloaded below for nopython)."""
    raise NotImplementedError("compiled code only")


@overload(_getrf)
def _getrf_impl(a, ipiv):
    # numba's own binding of LAPACK (the one np.linalg.inv uses), so this caches like any kernel
    xxgetrf = _LAPACK().numba_xxgetrf(a.dtype)
    kind = ord(get_blas_kind(a.dtype, "getrf"))

    def impl(a, ipiv):
        n = a.shape[0]
        return xxgetrf(kind, n, n, a.ctypes, n, ipiv.ctypes)
    return impl


@njit(**_OPTS)
def _lu_factor(A):
    """LU with partial pivoting (LAPACK getrf). Returns (LU, row swaps (0-based), ok); LU is
    Fortran-ordered, indexed LU[i, j] like A."""
    n = A.shape[0]
    LU = np.asfortranarray(A.copy())
    ipiv = np.empty(n, dtype=F_INT_nptype)
    info = _getrf(LU, ipiv)
    piv = np.empty(n, dtype=np.int64)
    for k in range(n):
        piv[k] = ipiv[k] - 1
    return LU, piv, info == 0


@njit(**_OPTS)
def _lu_solve(LU, piv, b, transposed):
    """x of A x = b (or A' x = b) from _lu_factor."""
    n = LU.shape[0]
    x = b.copy()
    if not transposed:
        for k in range(n):
            p = piv[k]
            if p != k:
                t = x[k]
                x[k] = x[p]
                x[p] = t
        for i in range(n):                  # L y = P b (unit diagonal)
            acc = x[i]
            for j in range(i):
                acc -= LU[i, j] * x[j]
            x[i] = acc
        for i in range(n - 1, -1, -1):      # U x = y
            acc = x[i]
            for j in range(i + 1, n):
                acc -= LU[i, j] * x[j]
            x[i] = acc / LU[i, i]
        return x
    for i in range(n):                      # U' w = b
        acc = x[i]
        for j in range(i):
            acc -= LU[j, i] * x[j]
        x[i] = acc / LU[i, i]
    for i in range(n - 1, -1, -1):          # L' v = w
        acc = x[i]
        for j in range(i + 1, n):
            acc -= LU[j, i] * x[j]
        x[i] = acc
    for k in range(n - 1, -1, -1):          # undo the row swaps
        p = piv[k]
        if p != k:
            t = x[k]
            x[k] = x[p]
            x[p] = t
    return x


@njit(**_OPTS)
def _inverse_norm1_estimate(LU, piv):
    """Hager-Higham estimate of ||A^-1||_1 from the LU factors (LAPACK's dlacon, as dgecon uses)."""
    n = LU.shape[0]
    x = np.full(n, 1.0 / n)
    y = _lu_solve(LU, piv, x, False)
    est = np.abs(y).sum()
    xi = np.where(y >= 0.0, 1.0, -1.0)
    z = _lu_solve(LU, piv, xi, True)
    j = int(np.argmax(np.abs(z)))
    for _ in range(4):
        x[:] = 0.0
        x[j] = 1.0
        y = _lu_solve(LU, piv, x, False)
        new = np.abs(y).sum()
        xi_new = np.where(y >= 0.0, 1.0, -1.0)
        if new <= est or np.all(xi_new == xi):
            est = max(est, new)
            break
        est = new
        xi = xi_new
        z = _lu_solve(LU, piv, xi, True)
        j_new = int(np.argmax(np.abs(z)))
        if abs(z[j_new]) <= abs(z[j]) and j_new != j and np.abs(z).max() <= z @ x:
            break
        j = j_new
    alt = np.empty(n)                        # Higham's safeguard vector
    for i in range(n):
        alt[i] = (1.0 if i % 2 == 0 else -1.0) * (1.0 + i / max(n - 1, 1))
    y = _lu_solve(LU, piv, alt, False)
    return max(est, 2.0 * np.abs(y).sum() / (3.0 * n))


@njit(**_OPTS)
def equilibrated_lu_solve(M, rhs, rtol):
    """x of M x = rhs by LU of the column-equilibrated M, with its reciprocal 1-norm condition
    estimate. Returns (ok, x, rcond); ok is False when rcond <= rtol (the caller's SVD decides)."""
    scale = _column_scale(M)
    Ms = M / scale
    LU, piv, ok = _lu_factor(Ms)
    if not ok:
        return False, np.zeros(M.shape[1]), 0.0
    rcond = 1.0 / (_norm1(Ms) * _inverse_norm1_estimate(LU, piv))
    if not rcond > rtol:
        return False, np.zeros(M.shape[1]), rcond
    return True, _lu_solve(LU, piv, rhs, False) / scale, rcond


# --- whole stages in one call (the per-call Python overhead, not the arithmetic, set the pace) ----
# geo = (forward, is_x, axes, offsets) of kinematics._ChainGeometry; ne, moments, ground = the
# argument tuples of newton_euler, joint_moments and ground_wrenches from newton_euler._Layout.
@njit(**_OPTS)
def _system(geo, ne, q, qd, root, gravity):
    forward, is_x, axes, offsets = geo
    (body, mass, com, inertia, n_cols, inc_body, inc_joint, inc_sign, inc_fcol, joint_point,
     con_joint, con_body, con_axis, con_col, act_joint, act_torque, act_body, act_axis, closed) = ne
    R, P, W, O = frames(forward, is_x, axes, offsets, q, root)
    omega, v_joint, wdot, alpha_b = rates(W, O, qd)
    G, K, A = newton_euler(R, P, W, O, omega, v_joint, wdot, alpha_b, qd, gravity, body, mass, com,
                           inertia, n_cols, inc_body, inc_joint, inc_sign, inc_fcol, joint_point,
                           con_joint, con_body, con_axis, con_col, act_joint, act_torque, act_body,
                           act_axis, closed)
    return G, K, A, R, P, closed


@njit(**_OPTS)
def _direct(geo, ne, q, qd, root, gravity, torques, rtol):
    """Direct dynamics (solve.direct_dynamics): (ok, [qdd; reactions], rcond, R, P). ok is False
    when the double-support system is rank deficient or the solution is not finite."""
    G, K, A, R, P, closed = _system(geo, ne, q, qd, root, gravity)
    rhs = K + A @ torques
    if closed:
        ok, x, rcond = equilibrated_lu_solve(G, rhs, rtol)
    else:
        x = np.linalg.solve(G, rhs)
        ok, rcond = True, 1.0
    return ok and np.isfinite(x).all(), x, rcond, R, P


@njit(**_OPTS)
def plant_step(geo, ne, moments_args, ground_args, q, qd, root_dyn, root, anchor, gravity, torques,
               dt, substeps, rk4, loop_tol, rtol, max_iter, act, slots, out, q_full, qd_full, qdd_full,
               reactions_full):
    """One plant tick (plant.Plant.step): every reaction at the tick's state, then `substeps`
    explicit Euler or RK4 steps with the torques held, each followed in double support by the
    loop projection. Writes [qdd; reactions] (n_x), joint moments (n_joints, 3), ground rows (2, 9;
    the CoPs moved from the dynamics' origin root_dyn to the plant's root) and the joint positions
    P (n + 1, 3, about root_dyn) one after another into `out` (plant.step_outputs reads them: one
    array the caller allocates costs less than several handed back); the new q, qd and qdd into the
    12-vectors q_full, qd_full, qdd_full at the chain's joints `act`, and the reactions into
    reactions_full at `slots` (the plant's fixed layout). Returns (ok, rcond, position error, orientation error, largest |qd| of the new
    state, whether the new q and qd are finite); ok False hands the tick to the reference path
    (singular or non-finite), which reports it."""
    n = q.shape[0]
    closed = ne[-1]
    ok, x, rcond, R, P = _direct(geo, ne, q, qd, root_dyn, gravity, torques, rtol)
    (n_joints, con_joint, con_body, con_axis, con_col, act_joint, act_torque, act_body,
     act_axis) = moments_args
    ankle, ankle_point, foot_com, foot_mg, toe = ground_args
    qdd = x[:n].copy()
    M = joint_moments(R, n, x[n:], torques, n_joints, con_joint, con_body, con_axis, con_col,
                      act_joint, act_torque, act_body, act_axis)
    ground = ground_wrenches(R, P, x[n:], M, ankle, ankle_point, foot_com, foot_mg, toe)
    for a in range(3):                 # translation invariance: the CoPs where the feet are
        shift = root[a] - root_dyn[a]
        ground[0, 6 + a] += shift
        if toe >= 0:
            ground[1, 6 + a] += shift
    qc = q.copy()
    vc = qd.copy()
    pos_err = 0.0
    ori_err = 0.0
    h = dt / max(substeps, 1)          # substeps = 0: the dynamics only, no step
    for i in range(substeps):
        if not ok:
            break
        if i == 0:
            k1 = qdd
        else:
            good, y, _, _, _ = _direct(geo, ne, qc, vc, root_dyn, gravity, torques, rtol)
            ok = ok and good
            k1 = y[:n]
        if rk4:
            v1 = vc
            v2 = vc + 0.5 * h * k1
            good, y, _, _, _ = _direct(geo, ne, qc + 0.5 * h * v1, v2, root_dyn, gravity, torques, rtol)
            ok = ok and good
            k2 = y[:n]
            v3 = vc + 0.5 * h * k2
            good, y, _, _, _ = _direct(geo, ne, qc + 0.5 * h * v2, v3, root_dyn, gravity, torques, rtol)
            ok = ok and good
            k3 = y[:n]
            v4 = vc + h * k3
            good, y, _, _, _ = _direct(geo, ne, qc + h * v3, v4, root_dyn, gravity, torques, rtol)
            ok = ok and good
            k4 = y[:n]
            qc = qc + h / 6.0 * (v1 + 2.0 * v2 + 2.0 * v3 + v4)
            vc = vc + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)
        else:
            qc, vc = qc + h * vc, vc + h * k1
        if closed:
            forward, is_x, axes, offsets = geo
            qc, vc, pos_err, ori_err = project_loop(forward, is_x, axes, offsets, qc, vc, root, anchor,
                                                    loop_tol, rtol, max_iter)
    k = 0
    for arr in (x, M.ravel(), ground.ravel(), P.ravel()):
        for i in range(arr.shape[0]):
            out[k + i] = arr[i]
        k += arr.shape[0]
    for i in range(n):
        q_full[act[i]] = qc[i]
        qd_full[act[i]] = vc[i]
        qdd_full[act[i]] = qdd[i]
    for i in range(slots.shape[0]):
        reactions_full[slots[i]] = x[n + i]
    fastest = 0.0
    finite = True
    for i in range(n):
        finite = finite and math.isfinite(qc[i]) and math.isfinite(vc[i])
        fastest = max(fastest, abs(vc[i]))
    return ok, rcond, pos_err, ori_err, fastest, finite


@njit(**_OPTS)
def computed_torque(geo, ne, q, qd, root, gravity, rows, act, u, weights, rtol, T_full, reaction):
    """Computed torque at (q, qd) for the command u (solve.inverse_dynamics), written into the
    12-vector T_full at the chain's joints `act`. Returns (ok, the reaction P[reaction] the caller
    reads (NaN for reaction < 0): the single-support stance ankle's vertical force, the contact
    QP's load)."""
    G, K, A, R, P, closed = _system(geo, ne, q, qd, root, gravity)
    ok, T, reactions = inverse_from_system(G, K, A, rows, act, u, weights, rtol, closed)
    for i in range(act.shape[0]):
        T_full[act[i]] = T[i]
    return ok, (reactions[reaction] if reaction >= 0 else np.nan)


def warm() -> None:
    """Compile (or load from the cache) every kernel on a small chain."""
    n = 3
    forward = np.array([False, True, True])
    is_x = np.array([True, False, True])
    axes = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    offsets = np.zeros((n, 3))
    q = np.zeros(n)
    root = np.zeros(3)
    R, P, W, O = frames(forward, is_x, axes, offsets, q, root)
    omega, v_joint, wdot, alpha_b = rates(W, O, q)
    m = np.array([1, 2], dtype=np.int64)
    X = np.zeros((2, 3))
    body_points(R, P, m, X)
    point_jacobians(W, O, m, X)
    point_biases(W, O, omega, v_joint, wdot, q, m, X)
    i1 = np.zeros(1, dtype=np.int64)
    f1 = np.ones(1)
    ax = np.array([[0.0, 0.0, 1.0]])
    newton_euler(R, P, W, O, omega, v_joint, wdot, alpha_b, q, 9.81, m, np.ones(2), X, X, n + 6,
                 i1, i1, f1, i1 + n, i1, i1, i1, ax, i1 + n + 3, i1, i1, i1, ax, True)
    joint_moments(R, n, np.zeros(6), np.zeros(12), 1, i1, i1, ax, i1 + n + 3, i1, i1, i1, ax)
    project_loop(forward, is_x, axes, offsets, q, q, root, P[n], 1e-12, 1e-9, 2)
    point_velocities(O, omega, v_joint, m, X)
    rotation_vector(R[n])
    Gp = np.array([[1.0], [0.0], [0.0]])
    _min_norm_torques(Gp, np.ones((3, 2)), np.ones(3), np.ones(2), 1e-9)
    solve(np.eye(2), np.ones(2))
    _column_scale(np.eye(2))
    _norm1(np.eye(2))
    act = np.zeros(1, dtype=np.int64)
    act.setflags(write=False)             # as PhaseChain.active
    inverse_from_system(np.eye(2), np.ones(2), np.eye(2), 2, act, np.ones(1), np.ones(1), 1e-9, False)
    inverse_from_system(np.eye(3)[:, :2].copy(), np.ones(3), np.eye(3), 3, act, np.ones(1), np.ones(1), 1e-9, True)
    ground_wrenches(R, P, np.ones(6), np.ones((2, 3)), 0, 1, np.zeros(3), 1.0, 1)
    mass_matrix(R, P, W, O, m, X, np.ones(2), np.ones((2, 3)))
    contact_rows(R, P, np.array([1, -1], dtype=np.int64), np.zeros(2), np.ones((2, 3)), np.zeros(2, dtype=np.int64),
                 np.ones((2, 9)), 0.6, 1.0, np.empty((2, 12)))
    equilibrated_lu_solve(np.eye(3) + 0.1, np.ones(3), 1e-9)
    direct_rhs(np.ones(2), np.eye(2), np.ones(2))
    _solve_torques_and_reactions(np.array([[1.0], [0.0]]), np.array([[0.0], [1.0]]), np.ones(2))
