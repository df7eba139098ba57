"""Analytic inverse kinematics of a leg and the double-support re-initialisation (sect. 3.5).

Entering double support, the landing foot is put flat on the ground at its touchdown heel
position, the other foot stays flat (toe angle 0, it will pivot about its toe joint), and both
legs are solved for the pelvis O1 kept where single support left it. The HAT orientation keeps
only its roll (a 5-joint leg cannot also hold its pitch; eq. 3.157 likewise drops it). Each
leg then reads, from the flat foot up (C_foot = I):

    C_1 e^{u1~ th_hr} e^{u2~ (th_hp + th_k + th_ap)} e^{u1~ th_ar} = I,   C_1 = e^{u1~ phi}
    ankle - hip = e^{u1~ beta} e^{u2~ th_hp} [(0,0,-a4) + e^{u2~ th_k} (0,0,-a6)],  beta = phi + th_hr

so th_ap = -(th_hp + th_k), th_ar = -beta; beta from the frontal-plane direction of the
leg, th_k from the law of cosines with sigma = +1 (the knee flexes backwards, sigma7 =
sigma6 = 1), th_hp from the sagittal angles (3.186-3.195).
Joint velocities (3.197-3.198): the flat leg's five by the pseudo-inverse of its 6 x 5
Jacobian for the HAT twist, the pivoting leg's six from the loop-closure equations.
"""
from __future__ import annotations

import numpy as np

from ..model.names import joint_index
from ..model.phases import Phase
from ..model.tree import WalkerModel
from .impact import energy_capped, loop_tangent, mass_matrix
from .kinematics import ChainKinematics
from .loop import closure_jacobian, pinv, project

LEG_JOINTS = {"left": (2, 4, 6, 8, 10), "right": (3, 5, 7, 9, 11)}   # hr, hp, k, ap, ar


class UnreachablePosture(ValueError):
    """The requested pelvis position cannot be reached by a leg (or only stretched)."""


def leg_ik(model: WalkerModel, hip: np.ndarray, ankle: np.ndarray, roll: float,
           side: str, knee_margin: float = 1e-3) -> dict:
    """Joint angles of one leg putting its flat foot's ankle at `ankle` below `hip`, with
    the HAT rolled by `roll` about x. Returns {theta_k: angle}."""
    p = model.params
    a4, a6 = p.a_thigh, p.a_shank
    d = np.asarray(ankle, float) - np.asarray(hip, float)
    beta = np.arctan2(d[1], -d[2])
    vx = d[0]
    vz = -np.hypot(d[1], d[2])
    r2 = vx * vx + vz * vz
    c_knee = (r2 - a4 * a4 - a6 * a6) / (2.0 * a4 * a6)
    if c_knee > np.cos(knee_margin) or c_knee < -1.0:
        raise UnreachablePosture(
            f"{side} leg cannot reach: hip-ankle distance {np.sqrt(r2):.4f} m, leg length "
            f"{a4 + a6:.4f} m (knee would be {'stretched' if c_knee > 0 else 'folded'})")
    th_k = np.arctan2(np.sqrt(1.0 - c_knee * c_knee), c_knee)        # sigma = +1
    wx, wz = -a6 * np.sin(th_k), -a4 - a6 * np.cos(th_k)
    th_hp = np.arctan2(vx, vz) - np.arctan2(wx, wz)
    th_hp = (th_hp + np.pi) % (2 * np.pi) - np.pi
    hr, hp, k, ap, ar = LEG_JOINTS[side]
    return {hr: beta - roll, hp: th_hp, k: th_k, ap: -(th_hp + th_k), ar: -beta}


def double_support_posture(model: WalkerModel, phase, o1: np.ndarray, roll: float,
                           flat_heel: np.ndarray, pivot_heel: np.ndarray) -> np.ndarray:
    """12-vector q of double-support `phase` with both feet flat at the given heel positions
    (z = 0) and O1 at `o1`, HAT rolled by `roll`."""
    p = model.params
    ph = Phase.of(phase)
    if not ph.double_support:
        raise ValueError("double_support_posture needs LDS or RDS")
    flat, pivot = ph.flat_side, ph.swing_side
    c, s = np.cos(roll), np.sin(roll)
    q = np.zeros(12)
    for side, heel in ((flat, flat_heel), (pivot, pivot_heel)):
        y_hip = p.a1_half if side == "left" else -p.a1_half
        hip = np.asarray(o1, float) + np.array([0.0, c * y_hip, s * y_hip])
        ankle = np.asarray(heel, float) + np.array([0.0, 0.0, p.a_ankle])
        for k, v in leg_ik(model, hip, ankle, roll, side).items():
            q[joint_index(k)] = v
    q[joint_index(ph.swing_toe)] = 0.0
    return q


def hat_roll(R1: np.ndarray) -> float:
    """Roll of the HAT about the earth x axis (the part of its orientation a leg can keep)."""
    return float(np.arctan2(R1[2, 1], R1[2, 2]))


def reinitialise(model: WalkerModel, phase, o1, roll, flat_heel, pivot_heel, v_o1, omega1,
                 rtol: float = 1e-9, tol: float = 1e-12, joint_rates=None):
    """Double-support initial state: posture by IK, velocities by pseudo-inverse + loop, or, with
    `joint_rates` = (rates (12,), their kinetic energy) given (the feasible gait's plastic impact,
    dynamics/impact.py), those rates projected onto the loop, their energy not exceeding it.
    Returns (q, qd, root_origin, toe_anchor, loop position error)."""
    p = model.params
    ph = Phase.of(phase)
    chain = ph.chain(model)
    q = double_support_posture(model, ph, o1, roll, flat_heel, pivot_heel)
    root_origin = np.asarray(flat_heel, float) + np.array([0.0, 0.0, p.a_ankle])
    toe_anchor = np.asarray(pivot_heel, float) + np.array([p.d_foot, 0.0, 0.0])
    qd = np.zeros(12)
    idx = chain.active
    if joint_rates is None:
        kin = ChainKinematics(model, chain, q, None, root_origin)
        # HAT twist Jacobian (angular; linear at O1) uses the flat leg's five joints only
        J_hat = np.vstack([kin.angular_jacobian(1), kin.point_jacobian(1, kin.origin(1))])[:, :5]
        V = np.concatenate([np.asarray(omega1, float), np.asarray(v_o1, float)])
        qd_chain = np.zeros(chain.n)
        qd_chain[:5] = pinv(J_hat, rtol) @ V
        Phi = closure_jacobian(kin)
        qd_chain[5:] = -pinv(Phi[:, 5:], rtol) @ (Phi[:, :5] @ qd_chain[:5])
        qd[idx] = qd_chain
    # the projected posture does not depend on the rates (only their tangent projection does)
    q, qd, err, _ = project(model, chain, q, qd, root_origin, toe_anchor, tol, rtol)
    if joint_rates is not None:                 # the plastic impact's rates, M-weighted onto the loop
        rates, energy = joint_rates
        qd = np.array(rates, dtype=float)
        kin_new = ChainKinematics(model, chain, q, None, root_origin)
        M = mass_matrix(model, kin_new)
        qd[idx] = energy_capped(model, kin_new, loop_tangent(model, kin_new, qd[idx], rtol, M), energy, M)
    return q, qd, root_origin, toe_anchor, err
