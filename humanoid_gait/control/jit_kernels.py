"""Compiled inner loops of the OPC (numba, cached on disk; see dynamics/kernels.py)."""
from __future__ import annotations

import numpy as np
from numba import njit

from ..dynamics.jit_kernels import body_points, frames, point_biases, point_jacobians, rates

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
def _null_space(Phi, rhs, rtol):
    """x_p = Phi^+ rhs and N spanning null(Phi) (rank-revealing SVD of Phi, relative cut-off rtol)."""
    U, sv, Vt = np.linalg.svd(Phi)
    rank = 0
    for k in range(sv.shape[0]):
        if sv[k] > rtol * sv[0]:
            rank += 1
    y = (U[:, :rank].T @ rhs) / sv[:rank]
    x_p = Vt[:rank].T @ y
    return x_p, np.ascontiguousarray(Vt[rank:].T)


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
def command_map(forward, is_x, axes, offsets, q, qd, root, m, local, rows, h, r, s, dt, closed, rtol):
    """The OPC's command accelerations over the chain's joints as an affine map of the references
    (opc.py, OptimalPredictiveController.prepare): qdd = x0 + Bp p* + Bv v*.

    Outputs and Jacobian at q, Jacobian at q + qd dt, the normal equations G qdd + K = 0 (3.141-3.143),
    in which K = K0 - Jp' (a p* + b v*), a = dt^2/2 h, b = dt^3 r, K0 = K at p* = v* = 0. SS: qdd =
    -G^-1 K. DS, the loop closure Phi qdd = -gamma as the equality (x_p = Phi^+ (-gamma), N spanning
    null(Phi)): qdd = x_p - L (G x_p + K), L = N (N'G N)^-1 N'; SS is the case L = G^-1, x_p = 0."""
    R, P, W, O = frames(forward, is_x, axes, offsets, q, root)
    p_now, J = _outputs(R, P, W, O, m, local, rows)
    Rp, Pp, Wp, Op = frames(forward, is_x, axes, offsets, q + qd * dt, root)
    _, Jp = _outputs(Rp, Pp, Wp, Op, m, local, rows)
    k = rows.shape[0]
    n = q.shape[0]
    G, K0 = _predictive_normal_equations(J, Jp, p_now, np.zeros(k), np.zeros(k), qd, h, r, s, dt)
    if closed:
        omega, v_joint, wdot, alpha_b = rates(W, O, qd)
        Phi, rhs = _loop_terms(W, O, P, omega, v_joint, wdot, alpha_b, qd)
        x_p, N = _null_space(Phi, rhs, rtol)
        L = np.ascontiguousarray(N @ np.linalg.solve(N.T @ G @ N, np.ascontiguousarray(N.T)))
    else:
        x_p = np.zeros(n)
        L = np.ascontiguousarray(np.linalg.solve(G, np.eye(n)))
    x0 = x_p - L @ (G @ x_p + K0)
    LJ = L @ np.ascontiguousarray(Jp.T)
    Bp = np.empty((n, k))
    Bv = np.empty((n, k))
    for j in range(k):
        a = 0.5 * dt * dt * h[j]
        b = dt * dt * dt * r[j]
        for i in range(n):
            Bp[i, j] = LJ[i, j] * a
            Bv[i, j] = LJ[i, j] * b
    return x0, Bp, Bv


def warm() -> None:
    n = 3
    J = np.ones((2, n))
    _predictive_normal_equations(J, J, np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(n),
                                 np.ones(2), np.ones(2), np.ones(n), 0.01)
    _null_space(np.ones((1, n)), np.ones(1), 1e-9)
    forward = np.array([False, True, True])
    is_x = np.array([True, False, True])
    axes = np.array([[1.0, 0, 0], [0, 1.0, 0], [1.0, 0, 0]])
    m = np.array([1, 2, 3], dtype=np.int64)
    rows = np.arange(7, dtype=np.int64)
    for closed in (False, True):
        command_map(forward, is_x, axes, np.full((n, 3), 0.1), np.full(n, 0.1), np.full(n, 0.1), np.zeros(3),
                    m, np.zeros((3, 3)), rows, np.ones(7), np.ones(7), np.ones(n), 0.01, closed, 1e-9)
