"""Heel strike as a plastic impact (the feasible gait; docs/contact.md, "Single support and transitions").

Entering double support, the landing foot stops. The thesis re-initialises the velocities from the
HAT twist by a pseudo-inverse (dynamics/reinit.py). That choice has no energy argument: on the feasible
gait it raised the kinetic energy at every touchdown by 0.04-0.06 J, because the swing thigh speeds up.
Here the post-impact joint rates are those of a perfectly plastic impact: the impulse acts at the
landing foot and the motion after it keeps that foot still, so

    qd+ = argmin (qd+ - qd-)' M (qd+ - qd-)  subject to  J_f qd+ = 0
        = qd- - M^-1 J_f' (J_f M^-1 J_f')^+ J_f qd-

M is the mass matrix of the single-support chain (stance foot welded) and J_f the landing foot's
6 x n twist Jacobian (angular; linear at its heel). qd+ is the M-orthogonal projection of qd- onto
the constraint's null space, so KE+ = KE- - 1/2 |qd- - qd+|_M^2 <= KE-: the impact only dissipates.
Joint rates are physical (the same theta_k whichever foot is the chain's root), so qd+ serves the
double-support chain directly (toe rate 0: both feet flat at the impact). At the re-initialised
posture (IK, a few mrad away) they are put on the loop's tangent by the same M-weighted projection
(loop_tangent), not the Euclidean one of loop.project, which can add energy. The posture change
itself (the HAT's pitch dropped, the heel put at z = 0) changes M(q) by a few mJ (RK4, 56 kg: +8 mJ
against the impact's loss of a few mJ); `energy_capped` scales the rates, which keeps them on the
loop's tangent, so that the kinetic energy after re-initialisation does not exceed the post-impact
energy 1/2 qd+' M qd+ at the touchdown posture.
"""
from __future__ import annotations

import numpy as np

from . import kernels
from .kinematics import ChainKinematics
from .loop import closure_jacobian, pinv


def _mass_spec(model, chain) -> tuple:
    """(chain body indices (B,), mass centres (B, 3), masses (B,), principal inertias (B, 3)) of the
    chain's massive bodies, kept in the chain's cache."""
    return chain.cache.get("mass_spec", lambda: _build_mass_spec(model, chain))


def _build_mass_spec(model, chain) -> tuple:
    bodies = [b for b in chain.bodies if model.bodies[b].mass > 0.0]
    return (np.array([chain.body_index[b] for b in bodies], dtype=np.int64),
            np.array([model.bodies[b].com for b in bodies], dtype=float),
            np.array([model.bodies[b].mass for b in bodies], dtype=float),
            np.array([model.bodies[b].inertia for b in bodies], dtype=float))


def mass_matrix(model, kin: ChainKinematics) -> np.ndarray:
    """M (n x n) of the chain: sum over bodies of m Jv' Jv + Jw' R I R' Jw (at the mass centres;
    one kernel call, kernels.mass_matrix)."""
    return kernels.mass_matrix(kin.R, kin.P, kin.W, kin.O, *_mass_spec(model, kin.chain))


def kinetic_energy(model, kin: ChainKinematics, qd_chain: np.ndarray, M: np.ndarray | None = None) -> float:
    """1/2 qd' M qd [J] of the chain at the posture of `kin` (qd over the chain's joints; M: its mass
    matrix there when the caller has it)."""
    M = mass_matrix(model, kin) if M is None else M
    return 0.5 * float(qd_chain @ M @ qd_chain)


def plastic_impact(model, kin: ChainKinematics, qd_chain: np.ndarray, rtol: float = 1e-9):
    """(qd+ over the chain's joints, its kinetic energy [J]) after the swing foot (the chain's end)
    strikes and sticks."""
    foot = kin.chain.end
    heel = kin.point(foot, (0.0, 0.0, -model.params.a_ankle))
    J = np.vstack([kin.angular_jacobian(foot), kin.point_jacobian(foot, heel)])
    M = mass_matrix(model, kin)
    Minv_Jt = np.linalg.solve(M, J.T)
    impulse = pinv(J @ Minv_Jt, rtol) @ (J @ qd_chain)
    qd_plus = qd_chain - Minv_Jt @ impulse
    return qd_plus, kinetic_energy(model, kin, qd_plus, M)


def loop_tangent(model, kin: ChainKinematics, qd_chain: np.ndarray, rtol: float = 1e-9,
                 M: np.ndarray | None = None) -> np.ndarray:
    """argmin (qd - qd_chain)' M (qd - qd_chain) subject to Phi qd = 0 (the double-support loop);
    M: the chain's mass matrix at kin's posture when the caller has it."""
    # over a basis N of null(Phi): qd = N z, z = (N'MN)^-1 N'M qd_chain. (M itself is singular: the
    # massless toe's column is zero; N'MN is not, as no loop motion is free of kinetic energy.)
    Phi = closure_jacobian(kin)
    M = mass_matrix(model, kin) if M is None else M
    _, sv, Vt = np.linalg.svd(Phi)
    rank = int(np.sum(sv > rtol * sv[0]))
    N = Vt[rank:].T
    MN = M @ N
    return N @ np.linalg.solve(N.T @ MN, MN.T @ qd_chain)


def energy_capped(model, kin: ChainKinematics, qd_chain: np.ndarray, cap: float,
                  M: np.ndarray | None = None) -> np.ndarray:
    """qd_chain scaled down so that 1/2 qd' M qd <= cap (unchanged when it already is; M as in
    loop_tangent)."""
    e = kinetic_energy(model, kin, qd_chain, M)
    return qd_chain * np.sqrt(cap / e) if e > cap > 0.0 else qd_chain
