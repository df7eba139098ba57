"""Compiled inner loops of the OPC (numba, cached on disk; see dynamics/kernels.py)."""
from __future__ import annotations

import numpy as np
from numba import njit

from ..dynamics.jit_kernels import (_apply_q, _complement, _full_rank, _householder_rows, body_points, frames,
                                    point_biases, point_jacobians, rates)

_OPTS = dict(cache=True, nogil=True, error_model="numpy")


@njit(**_OPTS)
def _predictive_normal_equations(J, Jp, p_now, p_des, v_des, qd, h, r, s, dt):
    """G, K of G qdd + K = 0 (3.141-3.143) for outputs p with Jacobian J at q and Jp at q + qd dt:
        L1 = p + 1/2 (J + Jp) qd dt - p*,  L2 = Jp qd - v*,  R = dt^2 r,  S = 4 dt^4 s
        G = dt^4/4 Jp' H Jp + dt^2 Jp' R Jp + S,  K = dt^2/2 Jp' H L1 + dt Jp' R L2."""
    m, n = J.shape
    G = np.zeros((n, n))
    K = np.zeros(n)
    dt2 = dt * dt
    for i in range(m):
        l1 = p_now[i] - p_des[i]
        l2 = -v_des[i]
        for j in range(n):
            l1 += 0.5 * (J[i, j] + Jp[i, j]) * qd[j] * dt
            l2 += Jp[i, j] * qd[j]
        wg = 0.25 * dt2 * dt2 * h[i] + dt2 * dt2 * r[i]
        wk = 0.5 * dt2 * h[i] * l1 + dt * dt2 * r[i] * l2
        for a in range(n):
            K[a] += Jp[i, a] * wk
            ga = Jp[i, a] * wg
            for b in range(n):
                G[a, b] += ga * Jp[i, b]
    for a in range(n):
        G[a, a] += 4.0 * dt2 * dt2 * s[a]
    return G, K


@njit(**_OPTS)
def _minimise(G, K):
    """qdd = -G^-1 K."""
    return -np.linalg.solve(G, K)


@njit(**_OPTS)
def _minimise_constrained(G, K, Phi, rhs, rtol):
    """argmin 1/2 x'G x + K'x subject to Phi x = rhs (null-space method, rank-revealing SVD of
    Phi with relative cut-off rtol): x = x_p + N z, x_p = Phi^+ rhs, N spanning null(Phi)."""
    U, sv, Vt = np.linalg.svd(Phi)
    rank = 0
    for k in range(sv.shape[0]):
        if sv[k] > rtol * sv[0]:
            rank += 1
    y = (U[:, :rank].T @ rhs) / sv[:rank]
    x_p = Vt[:rank].T @ y
    N = np.ascontiguousarray(Vt[rank:].T)
    z = -np.linalg.solve(N.T @ G @ N, N.T @ (G @ x_p + K))
    return x_p + N @ z


@njit(**_OPTS)
def _minimise_constrained_qr(G, K, Phi, rhs, rtol):
    """_minimise_constrained by a Householder QR of Phi' (Phi' = Q R: x_p = Q1 R'^-1 rhs, N = Q2)
    instead of an SVD (a 6 x 11 SVD costs as much as the rest of the command); the same minimum,
    to rounding. A Phi that is not of full row rank by this QR's diagonal (relative rtol) takes the
    SVD path, which decides its rank."""
    k, n = Phi.shape
    V = Phi.copy()
    v0s, vvs, diag = _householder_rows(V)
    if not _full_rank(diag, rtol):
        return _minimise_constrained(G, K, Phi, rhs, rtol)
    x_p = np.zeros(n)                    # R' y = rhs, R[i, j] = V[j, i] (i < j), R[j, j] = diag[j]
    for j in range(k):
        acc = rhs[j]
        for i in range(j):
            acc -= V[j, i] * x_p[i]
        x_p[j] = acc / diag[j]
    _apply_q(V, v0s, vvs, x_p)           # x_p = Q [y; 0]
    N = _complement(V, v0s, vvs)
    w = -np.linalg.solve(N.T @ G @ N, N.T @ (G @ x_p + K))
    return x_p + N @ w


@njit(**_OPTS)
def _outputs(R, P, W, O, m, local, rows):
    """Stacked positions (k,) and Jacobian (k, n) of the controlled points (kept rows only)."""
    X = body_points(R, P, m, local)
    J = point_jacobians(W, O, m, X)
    n = W.shape[0]
    k = rows.shape[0]
    p = np.empty(k)
    Jk = np.empty((k, n))
    for i in range(k):
        a, c = rows[i] // 3, rows[i] % 3
        p[i] = X[a, c]
        for j in range(n):
            Jk[i, j] = J[a, c, j]
    return p, Jk


@njit(**_OPTS)
def _loop_terms(W, O, P, omega, v_joint, wdot, alpha_b, qd):
    """Phi (6, n) and -gamma of the acceleration-level loop closure Phi qdd = -gamma (the chain
    end, the ground toe, neither turns nor moves)."""
    n = W.shape[0]
    end = np.array([n])
    x = np.empty((1, 3))
    x[0] = P[n]
    Jx = point_jacobians(W, O, end, x)
    bx = point_biases(W, O, omega, v_joint, wdot, qd, end, x)
    Phi = np.empty((6, n))
    rhs = np.empty(6)
    for a in range(3):
        for j in range(n):
            Phi[a, j] = W[j, a]
            Phi[3 + a, j] = Jx[0, a, j]
        rhs[a] = -alpha_b[n, a]
        rhs[3 + a] = -bx[0, a]
    return Phi, rhs


@njit(**_OPTS)
def command(forward, is_x, axes, offsets, q, qd, root, m, local, rows, p_des, v_des,
            h, r, s, dt, closed, rtol):
    """The OPC's command accelerations over the chain's joints (opc.py): outputs and Jacobian at q,
    Jacobian at q + qd dt, the normal equations, then SS: their solution; DS: the constrained
    minimum with the loop closure as the equality."""
    R, P, W, O = frames(forward, is_x, axes, offsets, q, root)
    p_now, J = _outputs(R, P, W, O, m, local, rows)
    Rp, Pp, Wp, Op = frames(forward, is_x, axes, offsets, q + qd * dt, root)
    _, Jp = _outputs(Rp, Pp, Wp, Op, m, local, rows)
    G, K = _predictive_normal_equations(J, Jp, p_now, p_des, v_des, qd, h, r, s, dt)
    if not closed:
        return _minimise(G, K)
    omega, v_joint, wdot, alpha_b = rates(W, O, qd)
    Phi, rhs = _loop_terms(W, O, P, omega, v_joint, wdot, alpha_b, qd)
    return _minimise_constrained(G, K, Phi, rhs, rtol)


@njit(**_OPTS)
def _combined_outputs(R, P, W, O, m, local, C):
    """Outputs y = C x (k,) and their Jacobian C J (k, n), x the stacked world coordinates (3P,) of
    the body-frame points local (P, 3) of chain bodies m: mass centres, differences of points."""
    X = body_points(R, P, m, local)
    J = point_jacobians(W, O, m, X)
    n = W.shape[0]
    npts = X.shape[0]
    return C @ X.reshape(3 * npts), C @ np.ascontiguousarray(J).reshape(3 * npts, n)


@njit(**_OPTS)
def command_combined(forward, is_x, axes, offsets, q, qd, root, m, local, C, p_des, v_des,
                     h, r, s, dt, closed, rtol, act, u_full):
    """As `command`, for outputs that are linear combinations C x of point coordinates (the
    feasible gait's whole-body mass centre, HAT tilt, swing-foot pitch and roll; control/opc.py);
    the command written into the 12-vector u_full at the chain's joints `act`."""
    R, P, W, O = frames(forward, is_x, axes, offsets, q, root)
    p_now, J = _combined_outputs(R, P, W, O, m, local, C)
    Rp, Pp, Wp, Op = frames(forward, is_x, axes, offsets, q + qd * dt, root)
    _, Jp = _combined_outputs(Rp, Pp, Wp, Op, m, local, C)
    G, K = _predictive_normal_equations(J, Jp, p_now, p_des, v_des, qd, h, r, s, dt)
    if not closed:
        qdd = _minimise(G, K)
    else:
        omega, v_joint, wdot, alpha_b = rates(W, O, qd)
        Phi, rhs = _loop_terms(W, O, P, omega, v_joint, wdot, alpha_b, qd)
        qdd = _minimise_constrained_qr(G, K, Phi, rhs, rtol)
    for i in range(act.shape[0]):
        u_full[act[i]] = qdd[i]


def warm() -> None:
    n = 3
    J = np.ones((2, n))
    G, K = _predictive_normal_equations(J, J, np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(n),
                                       np.ones(2), np.ones(2), np.ones(n), 0.01)
    _minimise(G + np.eye(n), K)
    _minimise_constrained(np.eye(n), K, np.ones((1, n)), np.ones(1), 1e-9)
    forward = np.array([False, True, True])
    is_x = np.array([True, False, True])
    axes = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    m = np.array([1, 2, 3], dtype=np.int64)
    rows = np.arange(7, dtype=np.int64)
    for closed in (False, True):
        command(forward, is_x, axes, np.full((n, 3), 0.1), np.full(n, 0.1), np.full(n, 0.1), np.zeros(3),
                m, np.zeros((3, 3)), rows, np.zeros(7), np.zeros(7), np.ones(7), np.ones(7), np.ones(n),
                0.01, closed, 1e-9)
        act = np.arange(n, dtype=np.int64)
        act.setflags(write=False)         # as PhaseChain.active
        command_combined(forward, is_x, axes, np.full((n, 3), 0.1), np.full(n, 0.1), np.full(n, 0.1),
                         np.zeros(3), m, np.zeros((3, 3)), np.ones((2, 9)), np.zeros(2), np.zeros(2),
                         np.ones(2), np.ones(2), np.ones(n), 0.01, closed, 1e-9, act, np.zeros(12))
