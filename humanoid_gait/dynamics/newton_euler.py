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

from ..model.tree import PhaseChain, WalkerModel
from . import kernels
from .kinematics import ChainKinematics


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


class ChainLayout:
    """What does not change from tick to tick for one chain: the row and column layout,
    the body-joint incidences and the mass properties."""

    def __init__(self, model: WalkerModel, chain: PhaseChain):
        self.labels, self.slices = reaction_layout(chain)
        self.joint_names = tuple(jt.name for jt in chain.joints)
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
        self.joint_point_index = np.array([chain.body_index[jt.point_body] for jt in chain.joints],
                                          dtype=np.int64)
        # flat arrays for kernels.newton_euler / kernels.joint_moments
        i64 = np.int64
        self.inc_body = np.array([r0 // 6 for r0, *_ in self.incidence], dtype=i64)
        self.inc_joint = np.array([ij for _, ij, *_ in self.incidence], dtype=i64)
        self.inc_sign = np.array([s for _, _, s, *_ in self.incidence], dtype=float)
        self.inc_fcol = np.array([fc for *_, fc, _ in self.incidence], dtype=i64)
        cons = [(ij, chain.body_index[b], ax, self.n + self.slices[jt.name][1].start + i)
                for ij, jt in enumerate(chain.joints) for i, (b, ax) in enumerate(jt.constraint_axes)]
        self.con_joint = np.array([c[0] for c in cons], dtype=i64)
        self.con_body = np.array([c[1] for c in cons], dtype=i64)
        self.con_axis = np.array([c[2] for c in cons], dtype=float)
        self.con_col = np.array([c[3] for c in cons], dtype=i64)
        acts = [(ij, k - 2, chain.body_index[model.joints[k].parent], model.joints[k].axis)
                for ij, jt in enumerate(chain.joints) for k in jt.thetas]
        self.act_joint = np.array([a[0] for a in acts], dtype=i64)
        self.act_torque = np.array([a[1] for a in acts], dtype=i64)
        self.act_body = np.array([a[2] for a in acts], dtype=i64)
        self.act_axis = np.array([a[3] for a in acts], dtype=float)
        self.m = self.m.astype(i64)
        self.com = self.com.astype(float)
        self.inertia = self.inertia.astype(float)
        self.closed = bool(chain.closed)
        # argument tuples of the stage kernels (kernels.plant_step, kernels.computed_torque)
        self.ne = (self.m, self.mass, self.com, self.inertia, self.n + self.n_react,
                   self.inc_body, self.inc_joint, self.inc_sign, self.inc_fcol, self.joint_point_index,
                   self.con_joint, self.con_body, self.con_axis, self.con_col,
                   self.act_joint, self.act_torque, self.act_body, self.act_axis, self.closed)
        self.moments_args = (len(self.slices), self.con_joint, self.con_body, self.con_axis,
                             self.con_col, self.act_joint, self.act_torque, self.act_body,
                             self.act_axis)

    def moments(self, kin, reactions, torques) -> np.ndarray:
        """(joints, 3): full moment the proximal body exerts at each joint of the chain."""
        return kernels.joint_moments(kin.R, self.n, reactions, torques, len(self.slices),
                                     self.con_joint, self.con_body, self.con_axis, self.con_col,
                                     self.act_joint, self.act_torque, self.act_body, self.act_axis)


def chain_layout(model: WalkerModel, chain: PhaseChain) -> ChainLayout:
    """The chain's ChainLayout, kept in the chain's cache (see kinematics.chain_geometry)."""
    return chain.cache.get("layout", lambda: ChainLayout(model, chain))


def assemble(model: WalkerModel, kin: ChainKinematics, gravity: float) -> NewtonEulerSystem:
    """The Newton-Euler system at the state of `kin` (memoised on it: the computed torque
    and the plant assemble the same state in one tick)."""
    memo = kin.systems
    system = memo.get(gravity)
    if system is None:
        system = memo[gravity] = _assemble(model, kin, gravity)
    return system


def _assemble(model: WalkerModel, kin: ChainKinematics, gravity: float) -> NewtonEulerSystem:
    lay = chain_layout(model, kin.chain)
    if kin.qd_active is None:
        raise ValueError("the Newton-Euler system needs joint velocities")
    G, K, A = kernels.newton_euler(
        kin.R, kin.P, kin.W, kin.O, kin.omega, kin.v_joint, kin.wdot_q, kin.alpha_bias,
        kin.qd_active, float(gravity), lay.m, lay.mass, lay.com, lay.inertia, lay.n + lay.n_react,
        lay.inc_body, lay.inc_joint, lay.inc_sign, lay.inc_fcol, lay.joint_point_index,
        lay.con_joint, lay.con_body, lay.con_axis, lay.con_col,
        lay.act_joint, lay.act_torque, lay.act_body, lay.act_axis, lay.closed)
    return NewtonEulerSystem(kin.chain, kin, G, K, A, 6 * len(lay.m), lay.labels, lay.slices)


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

    Fast path: LU of the column-equilibrated matrix with the reciprocal 1-norm condition
    estimate LAPACK's dgecon uses (kernels.equilibrated_lu_solve); when that is above `rtol` the LU solution is the exact one and
    `conditioning` is the estimate. Otherwise the SVD decides the rank and `conditioning` is the
    smallest kept / largest singular value."""
    ok, x, rcond = kernels.equilibrated_lu_solve(M, rhs, rtol)
    if ok:
        return x, M.shape[1], float(rcond)
    U, s, Vt, scale = equilibrated_svd(M)
    keep = s > rtol * s[0]
    r = int(keep.sum())
    y = (U[:, :r].T @ rhs) / s[:r]
    x = (Vt[:r].T @ y) / scale
    return x, r, s[r - 1] / s[0]
