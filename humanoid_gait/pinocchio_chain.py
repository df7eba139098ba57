"""Pinocchio models of the four phase chains, the independent reference for the dynamics
(tests and benchmarks).

They are built straight from the body parameters, not from the project's kinematic tree: each
chain is a fixed-base serial model rooted at the flat foot's ankle (the universe frame), walking up
the stance leg (joint axes negated: the chain runs against the anatomical direction), across the
pelvis and down the other leg; in double support it ends with the toe joint of the pivoting foot,
whose toe body gets a negligible inertia so that Pinocchio's factorisations stay regular (the weld
keeps it still). Pinocchio is imported here, so only callers that need it pay for it.
"""
import numpy as np
import pinocchio as pin


def _inertia(mass, com, principal):
    return pin.Inertia(mass, np.asarray(com, float), np.diag(principal))


def build_chain(p, phase):
    """Pinocchio model of phase 'LDS' | 'LSS' | 'RDS' | 'RSS' for WalkerParameters p.
    Returns (model, joint thetas in model order, toe frame id or None)."""
    left_flat = phase in ("LDS", "LSS")
    ds = phase in ("LDS", "RDS")
    st = {"hip_roll": 2, "hip_pitch": 4, "knee": 6, "ankle_pitch": 8, "ankle_roll": 10, "toe": 12}
    sw = {k: v + 1 for k, v in st.items()}
    if not left_flat:
        st, sw = sw, st
    y_stance_hip = p.a1_half if left_flat else -p.a1_half
    ex, ey = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
    model = pin.Model()
    model.gravity = pin.Motion(np.array([0, 0, -p.gravity]), np.zeros(3))
    thetas = []
    tiny = 1e-9

    def add(parent, k, axis, offset, mass=0.0, com=(0, 0, 0), principal=(tiny, tiny, tiny)):
        jid = model.addJoint(parent, pin.JointModelRevoluteUnaligned(axis),
                             pin.SE3(np.eye(3), np.asarray(offset, float)), f"theta{k}")
        # massless virtual links get a negligible inertia (pinocchio needs a regular M)
        if mass == 0.0:
            model.appendBodyToJoint(jid, _inertia(tiny, (0, 0, 0), (tiny, tiny, tiny)), pin.SE3.Identity())
        else:
            model.appendBodyToJoint(jid, _inertia(mass, com, principal), pin.SE3.Identity())
        thetas.append(k)
        return jid

    # stance leg, upwards from the ankle (frames at the joints, aligned at zero angles)
    j = add(0, st["ankle_roll"], -ex, (0, 0, 0))
    j = add(j, st["ankle_pitch"], -ey, (0, 0, 0), p.m_shank, (0, 0, p.a_shank - p.c_shank), p.inertia_shank)
    j = add(j, st["knee"], -ey, (0, 0, p.a_shank), p.m_thigh, (0, 0, p.a_thigh - p.c_thigh), p.inertia_thigh)
    j = add(j, st["hip_pitch"], -ey, (0, 0, p.a_thigh))
    j = add(j, st["hip_roll"], -ex, (0, 0, 0), p.m_hat, (0, -y_stance_hip, p.c_hat), p.inertia_hat)
    # swing/pivot leg, downwards from the other hip
    j = add(j, sw["hip_roll"], ex, (0, -2 * y_stance_hip, 0))
    j = add(j, sw["hip_pitch"], ey, (0, 0, 0), p.m_thigh, (0, 0, -p.c_thigh), p.inertia_thigh)
    j = add(j, sw["knee"], ey, (0, 0, -p.a_thigh), p.m_shank, (0, 0, -p.c_shank), p.inertia_shank)
    j = add(j, sw["ankle_pitch"], ey, (0, 0, -p.a_shank))
    j = add(j, sw["ankle_roll"], ex, (0, 0, 0), p.m_foot, (p.d_foot / 3, 0, -2 * p.a_ankle / 3), p.inertia_foot)
    toe_frame = None
    if ds:
        j = add(j, sw["toe"], ey, (p.d_foot, 0, -p.a_ankle))
        toe_frame = model.addFrame(pin.Frame("toe", j, 0, pin.SE3.Identity(), pin.FrameType.OP_FRAME))
    return model, thetas, toe_frame
