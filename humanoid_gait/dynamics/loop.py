"""Double-support loop closure: the toe of the pivoting foot is welded to the ground.

Position level: the chain's end frame (the toe) must sit at its ground anchor with C = I.
The residual is e = [rotation error (3); position error (3)] with the rotation error the
axis-angle vector of C_end; the Jacobian is [J_omega; J_v] of the end frame, the same rows as
the acceleration-level constraint in the Newton-Euler system. Gauss-Newton with a
rank-revealing pseudo-inverse projects (q, qd) back onto the constraint after each step.
"""
from __future__ import annotations

import numpy as np

from .kinematics import ChainKinematics


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """Axis-angle vector of a rotation matrix (log map), accurate near the identity."""
    c = np.clip(0.5 * (np.trace(R) - 1.0), -1.0, 1.0)
    angle = np.arccos(c)
    v = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    if angle < 1e-8:
        return v
    return v * (angle / np.sin(angle))


def closure_residual(kin: ChainKinematics, toe_anchor: np.ndarray) -> np.ndarray:
    end = kin.chain.end
    return np.concatenate([rotation_vector(kin.rotation(end)), kin.origin(end) - toe_anchor])


def closure_jacobian(kin: ChainKinematics) -> np.ndarray:
    end = kin.chain.end
    return np.vstack([kin.angular_jacobian(end), kin.point_jacobian(end, kin.origin(end))])


def pinv(M: np.ndarray, rtol: float) -> np.ndarray:
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    keep = s > rtol * s[0]
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


def project(model, chain, q, qd, root_origin, toe_anchor, tol=1e-12, rtol=1e-9, max_iter=20):
    """Project q onto the closed loop and qd onto its tangent space.
    Returns (q, qd, position error [m], orientation error [rad])."""
    q = np.array(q, dtype=float)
    idx = chain.active
    for it in range(max_iter + 1):
        kin = ChainKinematics(model, chain, q, None, root_origin)
        e = closure_residual(kin, toe_anchor)
        Phi = closure_jacobian(kin)
        if (np.linalg.norm(e[3:]) < tol and np.linalg.norm(e[:3]) < tol) or it == max_iter:
            break                                      # e, Phi belong to the q returned
        q[idx] -= pinv(Phi, rtol) @ e
    qd = np.array(qd, dtype=float)
    qd[idx] -= pinv(Phi, rtol) @ (Phi @ qd[idx])     # Phi at the final q
    return q, qd, float(np.linalg.norm(e[3:])), float(np.linalg.norm(e[:3]))
