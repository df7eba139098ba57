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


def assemble(model: WalkerModel, kin: ChainKinematics, gravity: float) -> NewtonEulerSystem:
    chain = kin.chain
    n = chain.n
    labels, slices = reaction_layout(chain)
    n_react = len(labels)
    n_rows = 6 * len(chain.moving_bodies) + (6 if chain.closed else 0)
    G = np.zeros((n_rows, n + n_react))
    K = np.zeros(n_rows)
    A = np.zeros((n_rows, 12))
    g_vec = np.array([0.0, 0.0, -gravity])

    # joint geometry in the world frame
    jpoint, jaxes, jcons = {}, {}, {}
    for jt in chain.joints:
        jpoint[jt.name] = kin.origin(jt.point_body)
        jaxes[jt.name] = [(k, kin.rotation(model.joints[k].parent) @ model.joints[k].axis)
                          for k in jt.thetas]
        jcons[jt.name] = [kin.rotation(b) @ ax for b, ax in jt.constraint_axes]

    for ib, b in enumerate(chain.moving_bodies):
        body = model.bodies[b]
        r0 = 6 * ib
        Rb = kin.rotation(b)
        gpos = kin.com(b)
        Iw = (Rb * body.inertia) @ Rb.T
        omega = kin.angular_velocity(b)
        Jv = kin.point_jacobian(b, gpos)
        Jw = kin.angular_jacobian(b)
        G[r0:r0 + 3, :n] = body.mass * Jv
        K[r0:r0 + 3] = body.mass * (g_vec - kin.point_bias(b, gpos))
        G[r0 + 3:r0 + 6, :n] = Iw @ Jw
        K[r0 + 3:r0 + 6] = -Iw @ kin.angular_bias(b) - cross(omega, Iw @ omega)
        for jt in chain.joints:
            if jt.distal == b:
                s = 1.0
            elif jt.proximal == b:
                s = -1.0
            else:
                continue
            fs, ms = slices[jt.name]
            G[r0:r0 + 3, n + fs.start:n + fs.stop] = -s * np.eye(3)
            G[r0 + 3:r0 + 6, n + fs.start:n + fs.stop] = -s * skew(jpoint[jt.name] - gpos)
            for i, c in enumerate(jcons[jt.name]):
                G[r0 + 3:r0 + 6, n + ms.start + i] = -s * c
            for k, a in jaxes[jt.name]:
                A[r0 + 3:r0 + 6, k - 2] += s * a

    if chain.closed:
        r0 = 6 * len(chain.moving_bodies)
        end = chain.end
        x = kin.origin(end)
        G[r0:r0 + 3, :n] = kin.angular_jacobian(end)
        K[r0:r0 + 3] = -kin.angular_bias(end)
        G[r0 + 3:r0 + 6, :n] = kin.point_jacobian(end, x)
        K[r0 + 3:r0 + 6] = -kin.point_bias(end, x)

    return NewtonEulerSystem(chain, kin, G, K, A, 6 * len(chain.moving_bodies), labels, slices)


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
    Returns (x, rank, smallest kept/largest singular value ratio)."""
    U, s, Vt, scale = equilibrated_svd(M)
    keep = s > rtol * s[0]
    r = int(keep.sum())
    y = (U[:, :r].T @ rhs) / s[:r]
    x = (Vt[:r].T @ y) / scale
    return x, r, s[r - 1] / s[0]
