"""The Pinocchio reference for the tests: the phase chains (humanoid_gait.pinocchio_chain, built
from the body parameters, not from the project's tree) and a KKT solve of the toe-welded chain."""
import numpy as np
import pinocchio as pin

from humanoid_gait.pinocchio_chain import build_chain  # noqa: F401  (re-exported for the tests)


def constrained_dynamics(model, data, q, v, tau, toe_frame):
    """KKT solve of the toe-welded chain: M a + b = tau + J^T lambda, J a + Jdot v = 0.
    Returns (a, lambda) with lambda the 6-D wrench on the toe (LOCAL_WORLD_ALIGNED at the toe
    joint: angular first as ordered below: linear (3), angular (3))."""
    M = pin.crba(model, data, q)
    M = np.triu(M) + np.triu(M, 1).T
    b = pin.rnea(model, data, q, v, np.zeros(model.nv))
    pin.computeJointJacobians(model, data, q)
    pin.forwardKinematics(model, data, q, v, np.zeros(model.nv))
    pin.updateFramePlacements(model, data)
    J = pin.getFrameJacobian(model, data, toe_frame, pin.LOCAL_WORLD_ALIGNED)
    gamma = pin.getFrameClassicalAcceleration(model, data, toe_frame, pin.LOCAL_WORLD_ALIGNED).vector
    nv = model.nv
    KKT = np.zeros((nv + 6, nv + 6))
    KKT[:nv, :nv] = M
    KKT[:nv, nv:] = -J.T
    KKT[nv:, :nv] = J
    rhs = np.concatenate([tau - b, -gamma])
    sol = np.linalg.solve(KKT, rhs)
    return sol[:nv], sol[nv:]
