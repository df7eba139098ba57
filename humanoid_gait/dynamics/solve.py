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

from ..model.phases import Phase
from ..model.tree import WalkerModel
from . import kernels
from .kinematics import ChainKinematics, chain_geometry
from .newton_euler import NewtonEulerSystem, chain_layout, assemble, equilibrated_svd, least_norm_solve

@dataclass
class DynamicsResult:
    qdd: np.ndarray                  # (12,) joint accelerations (0 for joints not in the phase)
    torques: np.ndarray              # (12,) the torques applied
    reactions: np.ndarray            # [F (world, N) of every joint; mu (N m)]
    reaction_labels: tuple
    ground: dict = field(default_factory=dict)   # side -> GroundWrench
    rank: int = 0                    # numerical rank of the solved system
    conditioning: float = 1.0        # smallest kept / largest singular value (DS), 1 in SS
    moments: np.ndarray | None = None   # (joints, 3) full joint moments, chain.joints order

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


def joint_moments(system: NewtonEulerSystem, model: WalkerModel, reactions, torques) -> np.ndarray:
    """(joints, 3): joint_moment of every joint of the chain, in chain.joints order."""
    return chain_layout(model, system.chain).moments(system.kin, np.asarray(reactions, dtype=float),
                                                np.asarray(torques, dtype=float))


@dataclass
class JointWrench:
    """Wrench the proximal body exerts on the distal one at a joint, earth frame: force [N],
    full moment [N m] (actuated + reaction components) about the joint point [m]."""

    force: np.ndarray
    moment: np.ndarray
    point: np.ndarray


def _ground_spec(model: WalkerModel, chain) -> tuple:
    """(welded side, its ankle's joint index, foot mass, foot com (body frame),
    ground-toe side, its toe joint index) of a chain, kept in the chain's cache."""
    return chain.cache.get("ground_spec", lambda: _build_ground_spec(model, chain))


def _build_ground_spec(model: WalkerModel, chain) -> tuple:
    phase = Phase.of(chain.phase)
    names = [jt.name for jt in chain.joints]
    side = phase.flat_side
    foot = model.bodies[chain.root]
    toe_side = phase.swing_side if chain.closed else None
    return (side, names.index(f"{side}_ankle"), float(foot.mass), np.asarray(foot.com, dtype=float),
            toe_side, names.index(f"{toe_side}_toe") if chain.closed else -1)


def ground_kernel_args(model: WalkerModel, chain, gravity: float) -> tuple:
    """The `ground_args` of kernels.plant_step / kernels.ground_wrenches for a chain."""
    _, i, mass, com, _, k = _ground_spec(model, chain)
    return (i, chain.body_index[chain.joints[i].point_body], com, mass * gravity, k)


def ground_sides(model: WalkerModel, chain) -> tuple:
    """(welded foot's side, ground toe's side or None) of the rows of kernels.ground_wrenches."""
    side, _, _, _, toe_side, _ = _ground_spec(model, chain)
    return side, toe_side


def stage_kernel_args(model: WalkerModel, chain) -> tuple:
    """(geo, ne, moments_args, ground_args, ground sides, dynamics origin): the per-chain
    arguments of the stage kernels (kernels.plant_step, kernels.computed_torque), kept on the chain."""
    return chain.cache.get("stage_kernel_args", lambda: (
        chain_geometry(model, chain).args, chain_layout(model, chain).ne, chain_layout(model, chain).moments_args,
        ground_kernel_args(model, chain, model.params.gravity), ground_sides(model, chain),
        dynamics_origin(model)))


def ground_wrenches(system: NewtonEulerSystem, model: WalkerModel, reactions, torques,
                    gravity: float, moments: np.ndarray | None = None) -> dict:
    """Ground reaction on the welded foot (through its ankle, plus the foot's weight) and, in
    double support, on the toe welded to the ground (massless: equal to minus the toe joint
    wrench). Moments are about the centre of pressure (vertical free moment only)."""
    kin = system.kin
    chain = system.chain
    if moments is None:
        moments = joint_moments(system, model, reactions, torques)
    side, i, mass, com, toe_side, k = _ground_spec(model, chain)
    rows = kernels.ground_wrenches(kin.R, kin.P, reactions, moments, i,
                                   chain.body_index[chain.joints[i].point_body], com,
                                   mass * gravity, k)
    out = {side: GroundWrench(rows[0, :3], rows[0, 3:6], rows[0, 6:])}
    if chain.closed:
        out[toe_side] = GroundWrench(rows[1, :3], rows[1, 3:6], rows[1, 6:])
    return out


def direct_dynamics(model: WalkerModel, kin: ChainKinematics, torques, gravity: float,
                    rtol: float = 1e-9) -> tuple:
    """Joint accelerations and every reaction for the given torques. Returns (result, system)."""
    torques = np.asarray(torques, dtype=float)
    system = assemble(model, kin, gravity)
    rhs = kernels.direct_rhs(system.known, system.torque_map, torques)
    n = system.n
    if system.chain.closed:
        x, rank, cond = least_norm_solve(system.gamma, rhs, rtol)
    else:
        x = kernels.solve(system.gamma, rhs)
        rank, cond = system.gamma.shape[0], 1.0
    qdd = np.zeros(12)
    qdd[system.chain.active] = x[:n]
    reactions = x[n:]
    moments = joint_moments(system, model, reactions, torques)
    res = DynamicsResult(qdd, torques.copy(), reactions, system.reaction_labels,
                         ground_wrenches(system, model, reactions, torques, gravity, moments),
                         rank, cond, moments)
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
    torques = np.zeros(12)
    w = np.ones(n) if weights is None else np.asarray(weights, dtype=float)[act]
    if chain.closed and not (w > 0).all():
        raise ValueError("computed-torque weights must be > 0")
    rows = system.n_dynamic_rows
    ok, T, reactions = kernels.inverse_from_system(system.gamma, system.known, system.torque_map,
                                                   rows, act, u[act], w, rtol, chain.closed)
    if not ok:                          # Gamma_P rank deficient (zero roll): the SVD decides
        Gq = system.gamma[:rows, :n]
        Gp = system.gamma[:rows, n:]
        A_T = system.torque_map[:rows][:, act]
        T, reactions = _min_norm_torques_svd(Gp, A_T, system.known[:rows] - Gq @ u[act], w, rtol)
    torques[act] = T
    return torques, reactions, system


def _min_norm_torques_svd(Gp, A_T, rhs, w, rtol):
    """jit_kernels._min_norm_torques (via inverse_from_system) with the left null space and the reactions from the SVD of the
    column-equilibrated Gamma_P (its rank decided by the cut-off rtol)."""
    U, s, Vt, scale = equilibrated_svd(Gp)
    r = int((s > rtol * s[0]).sum())
    U2 = U[:, r:]
    A = U2.T @ A_T                      # thesis's A (5 x 11 when Gamma_P has full rank)
    C = -U2.T @ rhs                     # thesis's C = M u + B
    Winv = 1.0 / w
    lam = np.linalg.lstsq((A * Winv) @ A.T, C, rcond=None)[0]
    T = Winv * (A.T @ lam)
    y = (U[:, :r].T @ (rhs + A_T @ T)) / s[:r]
    return T, (Vt[:r].T @ y) / scale
