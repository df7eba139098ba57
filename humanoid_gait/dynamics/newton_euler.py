"""Newton-Euler equations of a phase chain with every joint reaction as an unknown (sect. 3.2).

For each moving body b (mass m_b, mass centre G_b, inertia J_b) and each physical joint j
touching it (s = +1 when b is the distal body of j, -1 when proximal):

    m_b a_Gb                      = sum_j s F_j + m_b g                               (3.63)
    J_b alpha_b + w_b x J_b w_b   = sum_j s (M_j + (o_j - G_b) x F_j)                 (3.64)
    M_j = sum_k T_k a_k + sum_i mu_i c_i      (actuated axes a_k, constraint axes c_i)

F_j is the force the proximal body exerts on the distal one (Newton's third law is built in:
one unknown per joint), mu_i are the reaction-moment components that no actuator carries.
The equations are resolved in the earth frame (the thesis resolves them in body frames; the
two differ by an orthogonal transformation of rows and have the same solution). Accelerations
are linear in thetadd (kinematics.py), so the system is assembled as

    Gamma [thetadd; F; mu] = K + A_T T                                                (3.75)

SS: 36 x 36 (10 + 18 + 8). DS adds the 6 loop-closure rows (toe welded: its angular and
linear acceleration vanish, equivalent to 3.101-3.102) and the toe joint's 3 + 2 unknowns:
42 x 42 (11 + 21 + 10).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dgecon, dgetrf, dgetrs

from ..model.tree import PhaseChain, WalkerModel
from .kinematics import ChainKinematics, cross, skew


@dataclass
class NewtonEulerSystem:
    chain: PhaseChain
    kin: ChainKinematics
    gamma: np.ndarray        # (rows, n + n_reactions)
    known: np.ndarray        # K (rows,)
    torque_map: np.ndarray   # A_T (rows, 12): torque 12-vector -> right-hand side
    n_dynamic_rows: int      # 6 per moving body (the loop rows follow)
    reaction_labels: tuple
    joint_slices: dict       # joint name -> (force slice, moment slice) into the reaction vector

    @property
    def n(self) -> int:
        return self.chain.n

    @property
    def gamma_q(self) -> np.ndarray:
        return self.gamma[:, : self.n]

    @property
    def gamma_p(self) -> np.ndarray:
        return self.gamma[:, self.n:]


def reaction_layout(chain: PhaseChain):
    """Labels of the reaction vector [F of every joint (world x, y, z); mu of every joint]."""
    labels, slices = [], {}
    nf = 3 * len(chain.joints)
    off_mu = nf
    for i, jt in enumerate(chain.joints):
        labels_f = [f"{jt.name}.F{a}" for a in "xyz"]
        labels.extend(labels_f)
        nmu = len(jt.constraint_axes)
        slices[jt.name] = (slice(3 * i, 3 * i + 3), slice(off_mu, off_mu + nmu))
        off_mu += nmu
    for jt in chain.joints:
        for body, axis in jt.constraint_axes:
            ax = "xyz"[int(np.argmax(axis))]
            labels.append(f"{jt.name}.M{ax}{body}")
    return tuple(labels), slices


class _Layout:
    """What does not change from tick to tick for one chain: the row and column layout,
    the body-joint incidences and the mass properties."""

    def __init__(self, model: WalkerModel, chain: PhaseChain):
        self.labels, self.slices = reaction_layout(chain)
        self.n = chain.n
        self.n_react = len(self.labels)
        bodies = [model.bodies[b] for b in chain.moving_bodies]
        self.m = np.array([chain.body_index[b] for b in chain.moving_bodies])
        self.mass = np.array([b.mass for b in bodies])
        self.com = np.array([b.com for b in bodies])
        self.inertia = np.array([b.inertia for b in bodies])
        self.n_rows = 6 * len(bodies) + (6 if chain.closed else 0)
        # (body row, joint index, sign, force column, first mu column)
        self.incidence = []
        for ib, b in enumerate(chain.moving_bodies):
            for ij, jt in enumerate(chain.joints):
                s = 1.0 if jt.distal == b else (-1.0 if jt.proximal == b else 0.0)
                if s:
                    fs, ms = self.slices[jt.name]
                    self.incidence.append((6 * ib, ij, s, self.n + fs.start, self.n + ms.start))
        self.joint_point_index = np.array([chain.body_index[jt.point_body] for jt in chain.joints])
        self.cons = [[(chain.body_index[b], ax) for b, ax in jt.constraint_axes]
                     for jt in chain.joints]
        self.acts = [[(k - 2, chain.body_index[model.joints[k].parent], model.joints[k].axis)
                      for k in jt.thetas] for jt in chain.joints]


_LAYOUTS: dict = {}


def _layout(model: WalkerModel, chain: PhaseChain) -> _Layout:
    key = (id(model), chain.phase)
    lay = _LAYOUTS.get(key)
    if lay is None:
        lay = _LAYOUTS[key] = _Layout(model, chain)
    return lay


def assemble(model: WalkerModel, kin: ChainKinematics, gravity: float) -> NewtonEulerSystem:
    """The Newton-Euler system at the state of `kin` (memoised on it: the computed torque
    and the plant assemble the same state in one tick)."""
    memo = kin.__dict__.setdefault("_systems", {})
    system = memo.get(gravity)
    if system is None:
        system = memo[gravity] = _assemble(model, kin, gravity)
    return system


def _assemble(model: WalkerModel, kin: ChainKinematics, gravity: float) -> NewtonEulerSystem:
    chain = kin.chain
    lay = _layout(model, chain)
    n = lay.n
    G = np.zeros((lay.n_rows, n + lay.n_react))
    K = np.zeros(lay.n_rows)
    A = np.zeros((lay.n_rows, 12))
    g_vec = np.array([0.0, 0.0, -gravity])
    nb = len(lay.m)

    Rb = kin.R[lay.m]                                               # (B, 3, 3)
    gpos = kin.P[lay.m] + np.einsum("bij,bj->bi", Rb, lay.com)      # mass centres
    Iw = np.einsum("bij,bj,bkj->bik", Rb, lay.inertia, Rb)          # R J R'
    Jv, a_bias = kin.batch_jacobians(lay.m, gpos)
    Jw, al_bias = kin.batch_angular(lay.m)
    omega = kin.omega[lay.m]
    Iw_omega = np.einsum("bij,bj->bi", Iw, omega)
    rows = G[: 6 * nb].reshape(nb, 6, -1)
    rows[:, :3, :n] = lay.mass[:, None, None] * Jv
    rows[:, 3:, :n] = np.einsum("bij,bjk->bik", Iw, Jw)
    Kb = K[: 6 * nb].reshape(nb, 6)
    Kb[:, :3] = lay.mass[:, None] * (g_vec - a_bias)
    Kb[:, 3:] = -np.einsum("bij,bj->bi", Iw, al_bias) - cross(omega, Iw_omega)

    jpoint = kin.P[lay.joint_point_index]
    cons = [[kin.R[i] @ ax for i, ax in c] for c in lay.cons]
    acts = [[(col, kin.R[i] @ ax) for col, i, ax in a] for a in lay.acts]
    eye3 = np.eye(3)
    for r0, ij, s, fcol, mcol in lay.incidence:
        ib = r0 // 6
        G[r0:r0 + 3, fcol:fcol + 3] = -s * eye3
        G[r0 + 3:r0 + 6, fcol:fcol + 3] = -s * skew(jpoint[ij] - gpos[ib])
        for i, c in enumerate(cons[ij]):
            G[r0 + 3:r0 + 6, mcol + i] = -s * c
        for col, a in acts[ij]:
            A[r0 + 3:r0 + 6, col] += s * a

    if chain.closed:
        r0 = 6 * nb
        end = chain.end
        x = kin.origin(end)
        G[r0:r0 + 3, :n] = kin.angular_jacobian(end)
        K[r0:r0 + 3] = -kin.angular_bias(end)
        G[r0 + 3:r0 + 6, :n] = kin.point_jacobian(end, x)
        K[r0 + 3:r0 + 6] = -kin.point_bias(end, x)

    return NewtonEulerSystem(chain, kin, G, K, A, 6 * nb, lay.labels, lay.slices)


def equilibrated_svd(M: np.ndarray):
    """SVD of M with its columns scaled to unit norm (so a relative cut-off compares like with
    like: accelerations, forces and moments have different units). Returns U, s, Vt, scale
    with M = U diag(s) Vt diag(1/scale)."""
    scale = np.linalg.norm(M, axis=0)
    scale[scale == 0.0] = 1.0
    U, s, Vt = np.linalg.svd(M / scale, full_matrices=True)
    return U, s, Vt, scale


def least_norm_solve(M: np.ndarray, rhs: np.ndarray, rtol: float):
    """Rank-revealing solve of M x = rhs: the least-squares, least-(scaled-)norm solution.
    Returns (x, rank, conditioning).

    Fast path: LU of the column-equilibrated matrix with LAPACK's reciprocal condition
    estimate (dgecon); when that is above `rtol` the LU solution is the exact one and
    `conditioning` is the estimate. Otherwise the SVD decides the rank and `conditioning` is the
    smallest kept / largest singular value."""
    scale = np.linalg.norm(M, axis=0)
    scale[scale == 0.0] = 1.0
    Ms = M / scale
    lu, piv, info = dgetrf(Ms)
    if info == 0:
        rcond, _ = dgecon(lu, np.abs(Ms).sum(axis=0).max(), norm="1")
        if rcond > rtol:
            y, _ = dgetrs(lu, piv, rhs)
            return y / scale, M.shape[1], float(rcond)
    U, s, Vt, scale = equilibrated_svd(M)
    keep = s > rtol * s[0]
    r = int(keep.sum())
    y = (U[:, :r].T @ rhs) / s[:r]
    x = (Vt[:r].T @ y) / scale
    return x, r, s[r - 1] / s[0]
