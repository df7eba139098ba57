"""The Newton-Euler phase models against Pinocchio (an independent implementation), built in
the test from the same body parameters (test/pinocchio_reference.py)."""
import numpy as np
import pinocchio as pin
import pytest

from humanoid_gait.dynamics.impact import mass_matrix
from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.dynamics.solve import direct_dynamics, inverse_dynamics
from pinocchio_reference import build_chain, constrained_dynamics

RTOL = 1e-8
N_SAMPLES = 6


def random_state(rng, chain, spread=0.6):
    q, qd, a = np.zeros(12), np.zeros(12), np.zeros(12)
    idx = chain.active
    q[idx] = rng.uniform(-spread, spread, len(idx))
    qd[idx] = rng.uniform(-2.0, 2.0, len(idx))
    a[idx] = rng.uniform(-5.0, 5.0, len(idx))
    return q, qd, a


def rel(a, b):
    return np.max(np.abs(a - b)) / max(np.max(np.abs(b)), 1e-12)


@pytest.mark.parametrize("phase", ["LSS", "RSS"])
def test_single_support_matches_pinocchio(model, rng, phase):
    p = model.params
    pm, thetas, _ = build_chain(p, phase)
    pd = pm.createData()
    chain = model.chain(phase)
    assert tuple(thetas) == chain.thetas
    idx = chain.active
    for _ in range(N_SAMPLES):
        q, qd, a = random_state(rng, chain)
        kin = ChainKinematics(model, chain, q, qd)
        # inverse dynamics: computed torque = RNEA
        T, _, _ = inverse_dynamics(model, kin, a, p.gravity)
        tau = pin.rnea(pm, pd, q[idx], qd[idx], a[idx])
        assert rel(T[idx], tau) < RTOL
        # forward dynamics: plant = ABA
        res, _ = direct_dynamics(model, kin, T, p.gravity)
        assert rel(res.qdd[idx], pin.aba(pm, pd, q[idx], qd[idx], tau)) < RTOL
        # mass matrix and bias: T(u) = M u + b
        b_ours = inverse_dynamics(model, kin, np.zeros(12), p.gravity)[0][idx]
        M_pin = pin.crba(pm, pd, q[idx])
        M_pin = np.triu(M_pin) + np.triu(M_pin, 1).T
        kin0 = ChainKinematics(model, chain, q, np.zeros(12))
        M_ours = np.column_stack([
            inverse_dynamics(model, kin0, np.eye(12)[i], 0.0)[0][idx] for i in idx])
        assert rel(M_ours, M_pin) < RTOL
        assert rel(mass_matrix(model, kin), M_pin) < RTOL      # the impact's compiled mass matrix
        assert rel(b_ours, pin.rnea(pm, pd, q[idx], qd[idx], np.zeros(len(idx)))) < RTOL
        # ground wrench on the welded foot: Pinocchio's first joint wrench plus the foot weight
        pin.rnea(pm, pd, q[idx], qd[idx], a[idx])
        f1 = pd.f[1]                                    # in the frame of joint 1
        pin.forwardKinematics(pm, pd, q[idx])
        R1 = pd.oMi[1].rotation
        side = "left" if phase == "LSS" else "right"
        foot_weight = np.array([0.0, 0.0, p.m_foot * p.gravity])
        res_a, _ = direct_dynamics(model, kin, T, p.gravity)
        assert rel(res_a.ground[side].force, R1 @ f1.linear + foot_weight) < RTOL


@pytest.mark.parametrize("phase", ["LDS", "RDS"])
def test_double_support_matches_pinocchio_constrained_dynamics(model, rng, phase):
    p = model.params
    pm, thetas, toe = build_chain(p, phase)
    pd = pm.createData()
    chain = model.chain(phase)
    assert tuple(thetas) == chain.thetas
    idx = chain.active
    pivot = "right" if phase == "LDS" else "left"
    flat = "left" if phase == "LDS" else "right"
    for _ in range(N_SAMPLES):
        q, qd, _ = random_state(rng, chain)
        T = np.zeros(12)
        T[idx] = rng.uniform(-30.0, 30.0, len(idx))
        kin = ChainKinematics(model, chain, q, qd)
        res, _ = direct_dynamics(model, kin, T, p.gravity)
        ddq, lam = constrained_dynamics(pm, pd, q[idx], qd[idx], T[idx], toe)
        assert rel(res.qdd[idx], ddq) < RTOL
        # the ground wrench on the pivoting toe is the constraint force
        assert rel(res.ground[pivot].force, lam[:3]) < 1e-7
        # the flat foot carries the rest: total ground force = rate of momentum - weight
        pin.forwardKinematics(pm, pd, q[idx], qd[idx], ddq)
        pin.computeCentroidalMomentumTimeVariation(pm, pd, q[idx], qd[idx], ddq)
        dh = pd.dhg.linear                                   # d/dt of linear momentum
        weight = np.array([0.0, 0.0, (p.total_mass - p.m_foot) * p.gravity])
        total = res.ground[flat].force + res.ground[pivot].force
        foot_weight = np.array([0.0, 0.0, p.m_foot * p.gravity])
        assert rel(total, dh + weight + foot_weight) < 1e-7
