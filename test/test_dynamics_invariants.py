"""Physical invariants of the phase models: weight carried, action = reaction, energy,
closed loops, computed-torque consistency, and the zero-roll double-support singularity."""
import numpy as np
import pinocchio as pin
import pytest
from scipy.linalg import null_space

from humanoid_gait.config import load_config
from humanoid_gait.control.opc import loop_acceleration_terms
from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.dynamics.loop import closure_residual
from humanoid_gait.dynamics.plant import Plant
from humanoid_gait.dynamics.solve import direct_dynamics, inverse_dynamics
from humanoid_gait.dynamics.newton_euler import assemble
from humanoid_gait.dynamics.reinit import double_support_posture
from humanoid_gait.sim import build_model
from pinocchio_reference import build_chain

PHASES = ("LDS", "LSS", "RDS", "RSS")


def standing_posture(model, phase, half_width=0.08, stride=0.2, lean=0.0):
    """A feasible posture of any phase: both feet flat (toe angle 0), O1 0.8 m high."""
    ds_phase = {"LDS": "LDS", "LSS": "LDS", "RDS": "RDS", "RSS": "RDS"}[phase]
    y = half_width if ds_phase == "LDS" else -half_width
    return double_support_posture(model, ds_phase, np.array([lean, 0.0, 0.8]), 0.0,
                                  np.array([0.1, y, 0.0]), np.array([0.1 - stride, -y, 0.0]))


def consistent(kin, u):
    """The part of u that satisfies the acceleration-level loop closure (min-norm change)."""
    Phi, rhs = loop_acceleration_terms(kin)
    idx = kin.chain.active
    uc = u.copy()
    uc[idx] -= np.linalg.pinv(Phi) @ (Phi @ u[idx] - rhs)
    return uc


@pytest.mark.parametrize("phase", PHASES)
def test_static_posture_carries_the_total_weight(model, phase):
    p = model.params
    assert p.weight == pytest.approx(549.36, abs=1e-9)
    chain = model.chain(phase)
    q = standing_posture(model, phase)
    kin = ChainKinematics(model, chain, q, np.zeros(12))
    T, _, _ = inverse_dynamics(model, kin, np.zeros(12), p.gravity)
    res, _ = direct_dynamics(model, kin, T, p.gravity)
    assert np.max(np.abs(res.qdd)) < 1e-9                      # it stays put
    total = sum(w.force for w in res.ground.values())
    np.testing.assert_allclose(total, [0.0, 0.0, 549.36], atol=1e-8)
    assert len(res.ground) == (2 if chain.closed else 1)
    if chain.closed:                                            # split, both pushing down
        assert all(w.force[2] > 0 for w in res.ground.values())


@pytest.mark.parametrize("phase", ["LSS", "RSS"])
def test_every_joint_reaction_balances_the_subtree_beyond_it(model, rng, phase):
    """Newton's third law at every joint: the force the rest of the walker exerts across a
    joint equals the momentum rate minus weight of everything beyond it, summed from the
    kinematics alone (not from the Newton-Euler system)."""
    p = model.params
    chain = model.chain(phase)
    idx = chain.active
    q, qd = np.zeros(12), np.zeros(12)
    q[idx] = rng.uniform(-0.5, 0.5, len(idx))
    qd[idx] = rng.uniform(-1.5, 1.5, len(idx))
    T = np.zeros(12)
    T[idx] = rng.uniform(-40, 40, len(idx))
    kin = ChainKinematics(model, chain, q, qd)
    res, system = direct_dynamics(model, kin, T, p.gravity)
    g = np.array([0.0, 0.0, -p.gravity])
    bodies = chain.bodies
    for jt in chain.joints:
        # which side of the joint is away from the welded root?
        i_prox, i_dist = bodies.index(jt.proximal), bodies.index(jt.distal) if jt.distal in bodies else None
        beyond_is_distal = i_dist is not None and i_dist > i_prox
        cut = max(i_prox, i_dist) if i_dist is not None else i_prox
        beyond = [b for b in bodies[cut:] if model.bodies[b].mass > 0 and b != chain.root]
        net = np.zeros(3)
        for b in beyond:
            G = kin.com(b)
            a = kin.point_jacobian(b, G) @ res.qdd[idx] + kin.point_bias(b, G)
            net += model.bodies[b].mass * (a - g)
        F = res.joint_force(system, jt.name)            # proximal on distal
        across = F if beyond_is_distal else -F
        np.testing.assert_allclose(across, net, rtol=1e-9, atol=1e-9 * p.weight)


def test_kinetic_energy_is_conserved_without_torque_and_gravity():
    cfg = load_config(None, {"walker.gravity": 0.0, "simulation.integrator": "rk4"})
    model = build_model(cfg)
    plant = Plant(model, cfg["simulation"])
    rng = np.random.default_rng(7)
    chain = model.chain("LSS")
    q, qd = np.zeros(12), np.zeros(12)
    q[chain.active] = rng.uniform(-0.4, 0.4, chain.n)
    qd[chain.active] = rng.uniform(-1.0, 1.0, chain.n)
    plant.set_state(0.0, 0, "LSS", q, qd, np.zeros(3))
    pm, _, _ = build_chain(model.params, "LSS")
    pd = pm.createData()
    idx = chain.active

    def energy():
        return pin.computeKineticEnergy(pm, pd, plant.q[idx], plant.qd[idx])

    e0 = energy()
    drift = 0.0
    for _ in range(100):                                      # 1 s
        plant.step(np.zeros(12))
        drift = max(drift, abs(energy() - e0) / e0)
    print(f"\nRK4, dt = 0.01 s: kinetic energy {e0:.4f} J, max relative drift over 1 s {drift:.2e}")
    assert drift < 1e-6


@pytest.mark.parametrize("phase", ["LDS", "RDS"])
def test_double_support_loop_stays_closed(cfg, model, rng, phase):
    plant = Plant(model, cfg["simulation"])
    chain = model.chain(phase)
    q = standing_posture(model, phase)
    p = model.params
    flat = 0.08 if phase == "LDS" else -0.08
    root = np.array([0.1, flat, p.a_ankle])
    toe = np.array([-0.1 + p.d_foot, -flat, 0.0])
    qd = np.zeros(12)
    plant.set_state(0.0, 0, phase, q, qd, root, toe)
    kin = ChainKinematics(model, chain, plant.q, None, root)
    assert np.linalg.norm(closure_residual(kin, toe)) < 1e-9
    worst = 0.0
    for _ in range(60):
        kin = ChainKinematics(model, chain, plant.q, plant.qd, root)
        T, _, _ = inverse_dynamics(model, kin, np.zeros(12), p.gravity)
        T[chain.active] += rng.normal(0.0, 5.0, chain.n)         # disturb it
        out = plant.step(T)
        kin = ChainKinematics(model, chain, plant.q, None, root)
        err = np.linalg.norm(closure_residual(kin, toe)[3:])
        assert err < 1e-9 and out.loop_error < 1e-9
        worst = max(worst, err)
    print(f"\n{phase}: worst toe position error after a step {worst:.1e} m")


@pytest.mark.parametrize("phase", PHASES)
def test_computed_torque_reproduces_the_command_accelerations(model, rng, phase):
    p = model.params
    chain = model.chain(phase)
    idx = chain.active
    for _ in range(5):
        q = standing_posture(model, phase, lean=rng.uniform(-0.05, 0.05))
        if not chain.closed:
            q[idx] += rng.uniform(-0.3, 0.3, chain.n)
        qd = np.zeros(12)
        qd_free = rng.uniform(-1, 1, chain.n)
        if chain.closed:                           # velocities tangent to the loop
            Phi = loop_acceleration_terms(ChainKinematics(model, chain, q, np.zeros(12)))[0]
            qd_free -= np.linalg.pinv(Phi) @ (Phi @ qd_free)
        qd[idx] = qd_free
        u = np.zeros(12)
        u[idx] = rng.uniform(-5, 5, chain.n)
        kin = ChainKinematics(model, chain, q, qd)
        if chain.closed:
            u = consistent(kin, u)
        T, _, _ = inverse_dynamics(model, kin, u, p.gravity)
        res, _ = direct_dynamics(model, kin, T, p.gravity)
        np.testing.assert_allclose(res.qdd, u, rtol=0, atol=1e-9)


@pytest.mark.parametrize("phase", ["LDS", "RDS"])
def test_double_support_torques_are_the_weighted_minimum_norm(model, rng, phase):
    """The reaction elimination agrees with the full 36-equation system: among all (T, P)
    that satisfy the Newton-Euler equations for u, T minimises 1/2 T' W T."""
    p = model.params
    chain = model.chain(phase)
    idx = chain.active
    q = standing_posture(model, phase, lean=0.03)
    kin = ChainKinematics(model, chain, q, np.zeros(12))
    u = consistent(kin, np.where(np.isin(np.arange(12), idx), rng.uniform(-3, 3, 12), 0.0))
    w = np.zeros(12)
    w[idx] = rng.uniform(0.5, 3.0, chain.n)
    T, P, system = inverse_dynamics(model, kin, u, p.gravity, w)
    rows = system.n_dynamic_rows
    A_T = system.torque_map[:rows][:, idx]
    Gp = system.gamma[:rows, chain.n:]
    rhs = system.known[:rows] - system.gamma[:rows, :chain.n] @ u[idx]
    M = np.hstack([-A_T, Gp])
    x0 = np.linalg.lstsq(M, rhs, rcond=None)[0]
    N = null_space(M)
    NT = N[:chain.n]
    W = np.diag(w[idx])
    z = -np.linalg.solve(NT.T @ W @ NT, NT.T @ W @ x0[:chain.n])
    T_ref = x0[:chain.n] + NT @ z
    np.testing.assert_allclose(T[idx], T_ref, rtol=1e-8, atol=1e-8)
    np.testing.assert_allclose(M @ np.concatenate([T[idx], P]), rhs, atol=1e-8)


def test_double_support_at_and_near_zero_roll(model):
    """With every roll angle zero the 42 x 42 system loses rank (no hip yaw): the solve is
    rank-revealing, the accelerations stay unique and the weight is still carried."""
    p = model.params
    chain = model.chain("LDS")
    for half_width, expect_rank in ((p.a1_half, 41), (p.a1_half - 1e-4, 42)):
        q = standing_posture(model, "LDS", half_width=half_width, lean=0.02)
        rolls = q[[0, 1, 8, 9]]
        if expect_rank == 41:
            assert np.max(np.abs(rolls)) < 1e-12
        kin = ChainKinematics(model, chain, q, np.zeros(12))
        T, _, _ = inverse_dynamics(model, kin, np.zeros(12), p.gravity)
        res, _ = direct_dynamics(model, kin, T, p.gravity)
        assert res.rank == expect_rank
        assert np.all(np.isfinite(res.reactions))
        # accuracy follows the conditioning: ~1e-13 / (smallest/largest singular value)
        tol = max(1e-9, 1e-13 / res.conditioning)
        print(f"\nhalf width {half_width:.4f} m: rank {res.rank}, conditioning {res.conditioning:.1e}")
        np.testing.assert_allclose(res.qdd, 0.0, atol=tol)
        total = sum(w.force for w in res.ground.values())
        np.testing.assert_allclose(total, [0, 0, p.weight], atol=1e-7)
        # command accelerations that respect the loop are reproduced exactly
        rng = np.random.default_rng(3)
        u = np.zeros(12)
        u[chain.active] = rng.uniform(-2, 2, chain.n)
        u = consistent(kin, u)
        T, _, _ = inverse_dynamics(model, kin, u, p.gravity)
        res, _ = direct_dynamics(model, kin, T, p.gravity)
        np.testing.assert_allclose(res.qdd, u, atol=tol)


def test_reaction_vector_has_the_thesis_unknown_counts(model):
    for phase, (n_q, n_f, n_m) in {"LSS": (10, 18, 8), "LDS": (11, 21, 10)}.items():
        chain = model.chain(phase)
        system = assemble(model, ChainKinematics(model, chain, np.zeros(12), np.zeros(12)), 9.81)
        labels = system.reaction_labels
        assert chain.n == n_q
        assert sum(".F" in lab for lab in labels) == n_f
        assert sum(".M" in lab for lab in labels) == n_m
        assert system.gamma.shape == (n_q + n_f + n_m,) * 2


def test_step_output_joint_wrenches_balance_each_body(cfg, model):
    """The plant's per-joint wrenches (force and full moment) satisfy each moving body's
    Newton-Euler equations with the accelerations it returns (action = reaction per joint)."""
    from humanoid_gait.sim import Simulation

    sim = Simulation(cfg)
    sim.run(cycles=None, duration=0.4)                 # into single support
    plant = sim.stages.plant
    q, qd, phase = plant.q.copy(), plant.qd.copy(), plant.phase
    kin = ChainKinematics(model, model.chain(phase), q, qd, plant.root_origin)
    T, _, _ = inverse_dynamics(model, kin, np.zeros(12), model.params.gravity)
    out = plant.step(T)
    chain = model.chain(phase)
    g = np.array([0.0, 0.0, -model.params.gravity])
    for b in chain.moving_bodies:
        body = model.bodies[b]
        G = kin.com(b)
        a = kin.point_jacobian(b, G) @ out.qdd[chain.active] + kin.point_bias(b, G)
        alpha = kin.angular_jacobian(b) @ out.qdd[chain.active] + kin.angular_bias(b)
        R = kin.rotation(b)
        Iw = (R * body.inertia) @ R.T
        w = kin.angular_velocity(b)
        F, M = body.mass * g, np.zeros(3)
        for jt in chain.joints:
            s = 1.0 if jt.distal == b else (-1.0 if jt.proximal == b else 0.0)
            if s:
                jw = out.joints[jt.name]
                F = F + s * jw.force
                M = M + s * (jw.moment + np.cross(jw.point - G, jw.force))
        np.testing.assert_allclose(F, body.mass * a, atol=1e-8)
        np.testing.assert_allclose(M, Iw @ alpha + np.cross(w, Iw @ w), atol=1e-8)
