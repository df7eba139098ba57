"""The controlled outputs of the references (gait/reference.py, gait/zmp_reference.py) as functions
of the joint state: positions, velocities, Jacobian and bias J-dot q-dot, in the reference's label
order. Shared by the resolved-acceleration law and ControlContext.outputs."""
from __future__ import annotations

import numpy as np

from ..dynamics.kinematics import ChainKinematics
from ..model.phases import Phase
from ..model.tree import WalkerModel
from .opc import combined_spec


def controlled_point_terms(model: WalkerModel, kin: ChainKinematics, ds: bool):
    """(positions, velocities, Jacobian, bias Jdot qd) of the controlled points in the
    Reference's label order: SS O1, swing heel, G1 (9); DS O1, G1, pivot heel z (7)."""
    p = model.params
    o1 = kin.origin(1)
    g1 = kin.com(1)
    foot = Phase.of(kin.chain.phase).swing_foot
    heel = kin.point(foot, (0.0, 0.0, -p.a_ankle))
    rows = [(1, o1), (foot, heel), (1, g1)] if not ds else [(1, o1), (1, g1), (foot, heel)]
    pos = np.concatenate([x for _, x in rows])
    vel = np.concatenate([kin.point_velocity(b, x) for b, x in rows])
    jac = np.vstack([kin.point_jacobian(b, x) for b, x in rows])
    bias = np.concatenate([kin.point_bias(b, x) for b, x in rows])
    if ds:                                   # only the pivot heel's height is a task
        keep = np.r_[0:6, 8]
        pos, vel, jac, bias = pos[keep], vel[keep], jac[keep], bias[keep]
    return pos, vel, jac, bias


def combined_point_terms(model: WalkerModel, kin: ChainKinematics, ds: bool):
    """The same four for the feasible gait's outputs (gait/zmp_reference.py: whole-body CoM, O1
    height, HAT tilt, swing heel and foot pitch/roll; DS: the first five and the pivot heel's height),
    each a linear combination C x of body points (control/opc.py _combined_spec)."""
    m, local, C = combined_spec(model, kin.chain)
    bodies = [kin.chain.bodies[i] for i in m]
    X = [kin.point(b, x) for b, x in zip(bodies, local)]
    pos = C @ np.concatenate(X)
    vel = C @ np.concatenate([kin.point_velocity(b, x) for b, x in zip(bodies, X)])
    jac = C @ np.vstack([kin.point_jacobian(b, x) for b, x in zip(bodies, X)])
    bias = C @ np.concatenate([kin.point_bias(b, x) for b, x in zip(bodies, X)])
    return pos, vel, jac, bias
