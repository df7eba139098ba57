"""Compiled inner loops of the OPC (numba, cached on disk; see dynamics/kernels.py)."""
from __future__ import annotations

import numpy as np
from numba import njit

_OPTS = dict(cache=True, nogil=True, error_model="numpy")


@njit(**_OPTS)
def predictive_normal_equations(J, Jp, p_now, p_des, v_des, qd, h, r, s, dt):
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
def minimise(G, K):
    """qdd = -G^-1 K."""
    return -np.linalg.solve(G, K)


@njit(**_OPTS)
def minimise_constrained(G, K, Phi, rhs, rtol):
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


def warm() -> None:
    n = 3
    J = np.ones((2, n))
    G, K = predictive_normal_equations(J, J, np.zeros(2), np.zeros(2), np.zeros(2), np.zeros(n),
                                       np.ones(2), np.ones(2), np.ones(n), 0.01)
    minimise(G + np.eye(n), K)
    minimise_constrained(np.eye(n), K, np.ones((1, n)), np.ones(1), 1e-9)
