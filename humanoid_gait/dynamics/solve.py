"""Direct dynamics (plant) and reaction-eliminating inverse dynamics (computed torque).

Direct (3.76, 3.104): Gamma [thetadd; P] = K + A_T T.
  SS: 36 x 36, always regular for the open chain -> LU solve.
  DS: 42 x 42, singular when every roll angle is zero (no hip yaw: the yaw row of the loop
      Jacobian vanishes and the yaw-moment split between the feet is statically
      indeterminate). Solved rank-revealingly (column-equilibrated SVD, relative cut-off
      `rtol`): the least-squares / least-norm solution. Its null space lies in the reactions
      only (the mass matrix is positive definite), so the accelerations stay unique and the
      indeterminate yaw moment is split with the least norm.
Inverse (3.117-3.135), eliminating the reactions without row interchanges:
  SS: unknowns [T; P] from the square system [-A_T | Gamma_P][T; P] = K - Gamma_q u.
  DS: with U2 an orthonormal basis of the left null space of Gamma_P (the NE rows only),
      U2^T A_T T = U2^T (Gamma_q u - K) is the thesis's A T = C (5 x 11); the weighted
      minimum-norm torques are T = W^-1 A^T (A W^-1 A^T)^+ C (3.135), then P follows.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy.linalg import qr, solve_triangular

from ..model.tree import WalkerModel
from .kinematics import ChainKinematics, cross
from .newton_euler import NewtonEulerSystem, assemble, equilibrated_svd, least_norm_solve

FOOT_SIDE = {10: "left", 11: "right", 12: "left", 13: "right"}


@dataclass
class DynamicsResult:
    qdd: np.ndarray                  # (12,) joint accelerations (0 for joints not in the phase)
    torques: np.ndarray              # (12,) the torques applied
    reactions: np.ndarray            # [F (world, N) of every joint; mu (N m)]
    reaction_labels: tuple
    ground: dict = field(default_factory=dict)   # side -> GroundWrench
    rank: int = 0                    # numerical rank of the solved system
    conditioning: float = 1.0        # smallest kept / largest singular value (DS), 1 in SS

    def joint_force(self, system: NewtonEulerSystem, name: str) -> np.ndarray:
        return self.reactions[system.joint_slices[name][0]]


@dataclass
class GroundWrench:
    """Ground reaction on a foot: force [N] (world), moment [N m] about the CoP (vertical free
    moment only), centre of pressure [m] on the ground plane."""

    force: np.ndarray
    moment: np.ndarray
    cop: np.ndarray


def dynamics_origin(model: WalkerModel) -> np.ndarray:
    """Root origin used for dynamics: the welded foot's heel at the earth origin."""
    return np.array([0.0, 0.0, model.params.a_ankle])


def joint_moment(system: NewtonEulerSystem, model: WalkerModel, name: str,
                 reactions: np.ndarray, torques: np.ndarray) -> np.ndarray:
    """Full moment (actuated + reaction components) the proximal body exerts at joint `name`."""
    kin = system.kin
    jt = model.physical_joints[name]
    _, ms = system.joint_slices[name]
    m = np.zeros(3)
    for k in jt.thetas:
        m += torques[k - 2] * (kin.rotation(model.joints[k].parent) @ model.joints[k].axis)
    for mu, (b, ax) in zip(reactions[ms], jt.constraint_axes):
        m += mu * (kin.rotation(b) @ ax)
    return m


@dataclass
class JointWrench:
    """Wrench the proximal body exerts on the distal one at a joint, earth frame: force [N],
    full moment [N m] (actuated + reaction components) about the joint point [m]."""

    force: np.ndarray
    moment: np.ndarray
    point: np.ndarray


def joint_wrenches(system: NewtonEulerSystem, model: WalkerModel, reactions, torques) -> dict:
    """Every joint of the phase: name -> JointWrench."""
    kin = system.kin
    out = {}
    for jt in system.chain.joints:
        fs, _ = system.joint_slices[jt.name]
        out[jt.name] = JointWrench(reactions[fs].copy(),
                                   joint_moment(system, model, jt.name, reactions, torques),
                                   kin.origin(jt.point_body).copy())
    return out


def ground_wrenches(system: NewtonEulerSystem, model: WalkerModel, reactions, torques,
                    gravity: float) -> dict:
    """Ground reaction on the welded foot (through its ankle, plus the foot's weight) and, in
    double support, on the toe welded to the ground (massless: equal to minus the toe joint
    wrench)."""
    kin = system.kin
    chain = system.chain
    out = {}
    g_vec = np.array([0.0, 0.0, -gravity])
    root = chain.root
    side = FOOT_SIDE[root]
    name = f"{side}_ankle"
    fs, _ = system.joint_slices[name]
    o = kin.origin(model.physical_joints[name].point_body)
    foot = model.bodies[root]
    gpos = kin.com(root)
    force = -reactions[fs] - foot.mass * g_vec
    moment = -joint_moment(system, model, name, reactions, torques) - cross(
        gpos - o, foot.mass * g_vec)
    out[side] = _at_cop(force, moment, o)
    if chain.closed:
        side = FOOT_SIDE[chain.end]
        name = f"{side}_toe"
        fs, _ = system.joint_slices[name]
        o = kin.origin(chain.end)
        force = -reactions[fs]
        moment = -joint_moment(system, model, name, reactions, torques)
        out[side] = _at_cop(force, moment, o)
    return out


def _at_cop(force, moment_o, o) -> GroundWrench:
    fz = force[2]
    if abs(fz) < 1e-12:
        cop = np.array([o[0], o[1], 0.0])
    else:
        dx = (moment_o[1] + o[2] * force[0]) / fz
        dy = (o[2] * force[1] - moment_o[0]) / fz
        cop = np.array([o[0] - dx, o[1] - dy, 0.0])
    m_cop = moment_o + cross(o - cop, force)
    return GroundWrench(force, m_cop, cop)


def direct_dynamics(model: WalkerModel, kin: ChainKinematics, torques, gravity: float,
                    rtol: float = 1e-9) -> tuple:
    """Joint accelerations and every reaction for the given torques. Returns (result, system)."""
    torques = np.asarray(torques, dtype=float)
    system = assemble(model, kin, gravity)
    rhs = system.known + system.torque_map @ torques
    n = system.n
    if system.chain.closed:
        x, rank, cond = least_norm_solve(system.gamma, rhs, rtol)
    else:
        x = np.linalg.solve(system.gamma, rhs)
        rank, cond = system.gamma.shape[0], 1.0
    qdd = np.zeros(12)
    qdd[system.chain.active] = x[:n]
    reactions = x[n:]
    res = DynamicsResult(qdd, torques.copy(), reactions, system.reaction_labels,
                         ground_wrenches(system, model, reactions, torques, gravity), rank, cond)
    return res, system


def inverse_dynamics(model: WalkerModel, kin: ChainKinematics, u, gravity: float,
                     weights=None, rtol: float = 1e-9) -> tuple:
    """Torques (and reactions) that realise the accelerations u (12-vector) in the chain.

    SS: the unique torques. DS: the torques minimising 1/2 T' W T among those that satisfy the
    Newton-Euler equations with thetadd = u; u should satisfy the loop closure (the plant
    then reproduces it). Returns (torques (12,), reactions, system).
    """
    system = assemble(model, kin, gravity)
    chain = system.chain
    n = chain.n
    act = chain.active
    u = np.asarray(u, dtype=float)
    rows = system.n_dynamic_rows
    Gq = system.gamma[:rows, :n]
    Gp = system.gamma[:rows, n:]
    A_T = system.torque_map[:rows][:, act]
    rhs = system.known[:rows] - Gq @ u[act]
    torques = np.zeros(12)
    if not chain.closed:
        y = np.linalg.solve(np.hstack([-A_T, Gp]), rhs)
        torques[act] = y[:n]
        reactions = y[n:]
        return torques, reactions, system
    # left null space of Gamma_P: pivoted QR when it has full column rank, SVD otherwise
    scale = np.linalg.norm(Gp, axis=0)
    scale[scale == 0.0] = 1.0
    Q, R, perm = qr(Gp / scale, pivoting=True, mode="full", check_finite=False)
    d = np.abs(np.diag(R))
    full_rank = d[-1] > rtol * d[0]
    if full_rank:
        r = Gp.shape[1]
        U2 = Q[:, r:]
    else:
        U, s, Vt, scale = equilibrated_svd(Gp)
        r = int((s > rtol * s[0]).sum())
        U2 = U[:, r:]
    A = U2.T @ A_T                      # thesis's A (5 x 11 when Gamma_P has full rank)
    C = -U2.T @ rhs                     # thesis's C = M u + B
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)[act]
    if np.any(w <= 0):
        raise ValueError("computed-torque weights must be > 0")
    Winv = 1.0 / w
    AWA = (A * Winv) @ A.T
    lam = np.linalg.lstsq(AWA, C, rcond=None)[0]
    T = Winv * (A.T @ lam)
    torques[act] = T
    # reactions: (least-norm) solution of Gamma_P P = rhs + A_T T
    b = rhs + A_T @ T
    if full_rank:
        y = solve_triangular(R[:r, :r], Q[:, :r].T @ b, check_finite=False)
        reactions = np.empty(r)
        reactions[perm] = y
        reactions /= scale
    else:
        y = (U[:, :r].T @ b) / s[:r]
        reactions = (Vt[:r].T @ y) / scale
    return torques, reactions, system
