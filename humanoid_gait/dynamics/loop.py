"""Double-support loop closure: the toe of the pivoting foot is welded to the ground.

Position level: the chain's end frame (the toe) must sit at its ground anchor with C = I.
The residual is e = [rotation error (3); position error (3)] with the rotation error the
axis-angle vector of C_end; the Jacobian is [J_omega; J_v] of the end frame, the same rows as
the acceleration-level constraint in the Newton-Euler system. Gauss-Newton with a
rank-revealing pseudo-inverse projects (q, qd) back onto the constraint after each step.
"""
from __future__ import annotations

import numpy as np

from . import kernels
from .kinematics import ChainKinematics, chain_geometry


def closure_residual(kin: ChainKinematics, toe_anchor: np.ndarray) -> np.ndarray:
    """e = [axis-angle vector of C_end; toe position - anchor]."""
    end = kin.chain.end
    return np.concatenate([kernels.rotation_vector(kin.rotation(end)),
                           kin.origin(end) - np.asarray(toe_anchor, dtype=float)])


def closure_jacobian(kin: ChainKinematics) -> np.ndarray:
    end = kin.chain.end
    return np.vstack([kin.angular_jacobian(end), kin.point_jacobian(end, kin.origin(end))])


def pinv(M: np.ndarray, rtol: float) -> np.ndarray:
    U, s, Vt = np.linalg.svd(M, full_matrices=False)
    keep = s > rtol * s[0]
    return (Vt[keep].T / s[keep]) @ U[:, keep].T


def project(model, chain, q, qd, root_origin, toe_anchor, tol=1e-12, rtol=1e-9, max_iter=20):
    """Project q onto the closed loop and qd onto its tangent space (Gauss-Newton with the
    pseudo-inverse above; compiled: kernels.project_loop).
    Returns (q, qd, position error [m], orientation error [rad])."""
    geo = chain_geometry(model, chain)
    idx = geo.active
    q = np.array(q, dtype=float)
    qd = np.array(qd, dtype=float)
    qa, qda, pos_err, ori_err = kernels.project_loop(
        geo.forward, geo.is_x, geo.axes, geo.offsets, q[idx], qd[idx],
        np.asarray(root_origin, dtype=float), np.asarray(toe_anchor, dtype=float),
        float(tol), float(rtol), int(max_iter))
    q[idx] = qa
    qd[idx] = qda
    return q, qd, pos_err, ori_err
