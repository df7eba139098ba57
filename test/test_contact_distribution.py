"""Double-support contact-aware torque distribution (control/contact_distribution.py)."""
import copy

import numpy as np
import pytest

pytest.importorskip("daqp")

from humanoid_gait.config import load_config
from humanoid_gait.control.computed_torque import ComputedTorque
from humanoid_gait.control.contact_distribution import ContactDistribution, cone_rows
from humanoid_gait.control.opc import loop_acceleration_terms
from humanoid_gait.dynamics.contact import ContactModel, local_wrench
from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.dynamics.solve import direct_dynamics, dynamics_origin, inverse_dynamics
from humanoid_gait.dynamics.reinit import double_support_posture
from humanoid_gait.model.phases import Phase, is_double_support
from humanoid_gait.sim import build_model, build_stages, tick_once


@pytest.fixture(scope="module")
def cfg():
    return load_config(None, {"computed_torque.distribution": "contact_qp"})


@pytest.fixture(scope="module")
def model(cfg):
    return build_model(cfg)


def posture(model, phase, lean, rng):
    """A double-support posture (pivot toe flat), velocities tangent to the loop, and a command
    that respects the loop closure."""
    y = 0.08 if phase == "LDS" else -0.08
    q = double_support_posture(model, phase, np.array([lean, 0.0, 0.8]), 0.0,
                               np.array([0.1, y, 0.0]), np.array([-0.15, -y, 0.0]))
    chain = model.chain(phase)
    idx = chain.active
    Phi = loop_acceleration_terms(ChainKinematics(model, chain, q, np.zeros(12)))[0]
    qd = np.zeros(12)
    v = rng.uniform(-0.5, 0.5, chain.n)
    qd[idx] = v - np.linalg.pinv(Phi) @ (Phi @ v)
    kin = ChainKinematics(model, chain, q, qd, dynamics_origin(model))
    Phi, rhs = loop_acceleration_terms(kin)
    u = np.zeros(12)
    u[idx] = rng.uniform(-2, 2, chain.n)
    u[idx] -= np.linalg.pinv(Phi) @ (Phi @ u[idx] - rhs)
    return chain, q, qd, u, kin


def distribution(model, cfg, **qp):
    ct = copy.deepcopy(cfg["computed_torque"]["contact_qp"])
    ct.update(qp)
    return ContactDistribution(model, ct, cfg["contact"], 0.01, 0.02)


@pytest.mark.parametrize("phase", ["LDS", "RDS"])
def test_every_torque_of_the_family_realises_u_and_the_wrench_map_is_exact(model, cfg, phase):
    """T = T_mn + N z reproduces u through the plant's direct dynamics for any z, N is
    W-orthonormal, and the ground wrenches the plant computes are w0 + Wz z."""
    rng = np.random.default_rng(7)
    p = model.params
    d = distribution(model, cfg)
    cm = ContactModel(p, cfg["contact"], cfg["phase_selector"]["heel_contact_height"])
    for _ in range(3):
        chain, q, qd, u, kin = posture(model, phase, rng.uniform(-0.05, 0.05), rng)
        idx = chain.active
        w = rng.uniform(0.5, 2.0, 12)
        cc, (ok, T_mn, N, w0, Wz, G, h, o1) = d.problem(chain, q[idx], qd[idx], u[idx], w[idx], 1e-9)
        assert ok
        np.testing.assert_allclose(N.T @ (w[idx][:, None] * N), np.eye(6), atol=1e-10)
        T_ref, _, _ = inverse_dynamics(model, kin, u, p.gravity, w)
        np.testing.assert_allclose(T_mn, T_ref[idx], rtol=0, atol=1e-8)
        flat, pivot = cc.flat_side, cc.toe_side
        ph = Phase.of(phase)                     # the QP's areas: the flat sole and the toe pad
        rects = {ph.flat_side: cm.sole(kin, ph.flat_foot), ph.swing_side: cm.toe_pad(kin, ph.swing_toe)}
        for z in (np.zeros(6), rng.normal(0, 30, 6)):
            T = np.zeros(12)
            T[idx] = T_mn + N @ z
            res, _ = direct_dynamics(model, kin, T, p.gravity)
            np.testing.assert_allclose(res.qdd, u, rtol=0, atol=1e-9)
            for f, side in enumerate((flat, pivot)):
                g = res.ground[side]
                fl, tl = local_wrench(rects[side], g.force, g.moment, g.cop)
                np.testing.assert_allclose(w0[f] + Wz[f] @ z, np.concatenate([fl, tl]), rtol=0,
                                           atol=1e-7 * p.weight)
            np.testing.assert_allclose(G @ z - h, np.concatenate([cc.C_flat @ (w0[0] + Wz[0] @ z) - cc.b_flat,
                                                                  cc.C_toe @ (w0[1] + Wz[1] @ z) - cc.b_toe]),
                                       atol=1e-8 * p.weight)


def test_cone_rows_are_the_contact_check():
    """C w <= b holds exactly when dynamics/contact.py's closed form does (on random wrenches),
    with the friction pyramid mu_force inside the circular cone."""
    rng = np.random.default_rng(1)
    X, Y, mu = 0.1, 0.04, 0.6
    C, b = cone_rows(X, Y, mu, mu, 1.0)
    agree = 0
    for _ in range(4000):
        f = np.array([rng.normal(0, 30), rng.normal(0, 30), rng.uniform(-10, 200)])
        tau = np.array([rng.normal(0, 5), rng.normal(0, 10), rng.normal(0, 3)])
        w = np.concatenate([f, tau])
        rows_ok = bool(np.all(C @ w <= b))
        tmin = -mu * (X + Y) * f[2] + abs(Y * f[0] - mu * tau[0]) + abs(X * f[1] - mu * tau[1])
        tmax = mu * (X + Y) * f[2] - abs(Y * f[0] + mu * tau[0]) - abs(X * f[1] + mu * tau[1])
        ref = (f[2] >= 1.0 and abs(f[0]) <= mu * f[2] and abs(f[1]) <= mu * f[2]
               and abs(tau[0]) <= Y * f[2] and abs(tau[1]) <= X * f[2] and tmin <= tau[2] <= tmax)
        assert rows_ok == ref
        agree += ref
    assert agree > 50                    # both outcomes were exercised


@pytest.mark.parametrize("phase", ["LDS", "RDS"])
def test_with_inactive_contact_rows_the_qp_is_the_weighted_minimum_norm(model, cfg, phase):
    """Rectangles 20 m wide, mu = 100, no minimum load, no load term and no rate bound: no row is
    active, so the QP returns the thesis's weighted minimum-norm torques."""
    rng = np.random.default_rng(11)
    ct = dict(cfg["computed_torque"]["contact_qp"], load_weight=0.0, max_load_rate=100.0)
    p = model.params
    for _ in range(3):
        chain, q, qd, u, kin = posture(model, phase, rng.uniform(-0.05, 0.05), rng)
        idx = chain.active
        w = rng.uniform(0.5, 2.0, 12)
        d = ContactDistribution(model, ct, cfg["contact"], 0.01, 0.02)
        cc = d._constants(chain)
        cc.C_flat, cc.b_flat = cone_rows(10.0, 10.0, 100.0, 100.0, -10 * p.weight)
        cc.C_toe, cc.b_toe = cone_rows(10.0, 10.0, 100.0, 100.0, -10 * p.weight)
        T = d.torques(chain, q[idx], qd[idx], u[idx], w[idx], 1e-9)
        assert d.info["status"] == "ok"
        T_ref, _, _ = inverse_dynamics(model, kin, u, p.gravity, w)
        np.testing.assert_allclose(T, T_ref[idx], rtol=0, atol=1e-8)


def test_min_norm_distribution_is_the_thesis_path(model, cfg):
    """distribution: min_norm builds no QP and gives exactly inverse_dynamics' torques."""
    ct = dict(cfg["computed_torque"], distribution="min_norm")
    stage = ComputedTorque(model, ct, 1e-9, cfg["contact"])
    assert stage.distribution is None
    rng = np.random.default_rng(5)
    chain, q, qd, u, kin = posture(model, "LDS", 0.02, rng)
    T = stage.compute("LDS", q, qd, u)
    T_ref, _, _ = inverse_dynamics(model, kin, u, model.params.gravity, stage.weighting(qd))
    np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-9)


@pytest.fixture(scope="module")
def run_2_cycles(cfg):
    """Every double-support tick of a default 2-cycle run with the QP: (phase, QP info,
    contacts, the controller's command, the plant's accelerations)."""
    st = build_stages(cfg)
    d = st.torque.distribution
    start, prev, done, rows = st.plant.phase, st.plant.phase, 0, []
    loads = {}
    while st.plant.t < 6.0:
        phase, pts, vel, ref, u, T = tick_once(st)
        if phase == start and prev != start:
            done += 1
            if done >= 2:
                break
        prev = phase
        out = st.plant.step(T)
        now = {s: c.normal_force for s, c in out.contacts.items()}
        change = max(abs(now.get(s, 0.0) - loads.get(s, 0.0)) for s in set(now) | set(loads))
        if is_double_support(phase) and out.tick > 0:
            rows.append((phase, dict(d.info), out.contacts, u, out.qdd, change))
        loads = now
    assert done == 2
    return st, rows


def test_qp_torques_reproduce_the_command_in_the_run(run_2_cycles):
    st, rows = run_2_cycles
    for phase, info, contacts, u, qdd, _ in rows:
        np.testing.assert_allclose(qdd, u, rtol=0, atol=1e-9)


def test_load_rows_hold_through_every_double_support_of_the_run(run_2_cycles):
    """Today's gait puts the motion's total wrench outside the two cones on most double-support
    ticks (the slack reports by how much), but the load rows (priority) still hold: the
    leading foot's first tick and every change <= 0.1 BW, the trailing foot leaves with
    0.02..0.1 BW; wherever no slack was needed both contacts pass the plant's check."""
    st, rows = run_2_cycles
    W = st.model.params.weight
    d = st.torque.distribution
    for i, (phase, info, contacts, u, qdd, change) in enumerate(rows):
        assert change <= 0.1 * W + 1e-6, (i, change / W)
        if info["status"] == "ok":
            assert all(c.feasible for c in contacts.values())
        else:
            assert info["slack"] > 0 and info["slack_by"]
        last = i + 1 == len(rows) or rows[i + 1][0] != phase
        if last and i + 1 < len(rows):
            trail = min(contacts.values(), key=lambda c: c.normal_force)
            assert 0.02 * W <= trail.normal_force <= 0.1 * W


def test_quasi_static_double_support_is_feasible_and_ramps_the_load(model, cfg):
    """The pelvis moved (forward and sideways, the COM from over the trailing toe towards the
    leading foot) through static double-support postures (qd = 0, u = 0): every tick needs no slack, the plant's check
    passes on both feet, the leading foot starts below 0.1 BW, loads change by at most the
    rate and the leading foot's share follows the ramp while the cones allow it."""
    p = model.params
    W = p.weight
    rate = cfg["computed_torque"]["contact_qp"]["max_load_rate"] * W
    d = ContactDistribution(model, cfg["computed_torque"]["contact_qp"], cfg["contact"], 0.01, -0.04)
    cm = ContactModel(p, cfg["contact"], cfg["phase_selector"]["heel_contact_height"])
    chain = model.chain("LDS")
    idx = chain.active
    d.single_support("right", W)                    # the trailing foot carried the weight
    prev = {"left": 0.0, "right": W}
    lead, on_ramp = [], []
    for s in np.linspace(0.0, 1.0, 14):
        o1 = np.array([0.04 + 0.10 * s, -0.065 + 0.165 * s, 0.74])
        q = double_support_posture(model, "LDS", o1, 0.0,
                                   np.array([0.1, 0.08, 0.0]), np.array([-0.22, -0.08, 0.0]))
        T = np.zeros(12)
        T[idx] = d.torques(chain, q[idx], np.zeros(11), np.zeros(11), np.ones(11), 1e-9)
        assert d.info["status"] == "ok", d.info
        kin = ChainKinematics(model, chain, q, np.zeros(12), dynamics_origin(model))
        res, _ = direct_dynamics(model, kin, T, p.gravity)
        np.testing.assert_allclose(res.qdd, 0.0, atol=1e-9)
        contacts = cm.evaluate(kin, Phase.of("LDS"), res.ground)
        assert all(c.feasible for c in contacts.values()), contacts
        for side, c in contacts.items():
            assert abs(c.normal_force - prev[side]) <= rate + 1e-6
            prev[side] = c.normal_force
        lead.append(contacts["left"].normal_force)
        on_ramp.append(abs(lead[-1] - d.info["target"]) < 0.01 * W)
    assert lead[0] <= 0.1 * W
    assert np.all(np.diff(lead) > -1e-6) and lead[-1] > 0.6 * W
    assert sum(on_ramp) >= len(on_ramp) // 2         # off it only where a row binds


def test_zero_roll_falls_back_to_the_minimum_norm_path(model, cfg):
    """With every roll angle zero the yaw split is indeterminate (Gamma_P loses rank): the QP
    reports it and the stage returns the rank-revealing minimum-norm torques."""
    p = model.params
    q = double_support_posture(model, "LDS", np.array([0.02, 0.0, 0.8]), 0.0,
                               np.array([0.1, p.a1_half, 0.0]), np.array([-0.1, -p.a1_half, 0.0]))
    assert np.max(np.abs(q[[0, 1, 8, 9]])) < 1e-12
    stage = ComputedTorque(model, cfg["computed_torque"], 1e-9, cfg["contact"])
    T = stage.compute("LDS", q, np.zeros(12), np.zeros(12))
    assert stage.distribution.info["status"] == "singular"
    kin = ChainKinematics(model, model.chain("LDS"), q, np.zeros(12))
    T_ref, _, _ = inverse_dynamics(model, kin, np.zeros(12), p.gravity, stage.weighting(np.zeros(12)))
    np.testing.assert_allclose(T, T_ref, rtol=0, atol=1e-9)


@pytest.mark.parametrize("heel_down_counts", [True, False])
def test_the_pivoting_foot_stands_on_its_sole_while_its_heel_is_down(heel_down_counts):
    """The start posture of the previous default (the mass centre 10 cm behind the leading heel,
    behind the trailing foot's toe pad; its heel flat on the ground): the QP plans the pivoting foot
    on its whole sole, as the plant checks it, and holds every contact condition at tick 0. On its
    toe pad alone (a heel that never counts as down) no split holds the motion's moment."""
    cfg = load_config(None, {"gait.start_o1_behind_heel": 0.10})
    st = build_stages(cfg)
    if not heel_down_counts:
        st.torque.heel_contact_height = -np.inf
    phase, pts, vel, ref, u, T = tick_once(st)
    assert is_double_support(phase) and abs(pts[Phase.of(phase).swing_heel, 2]) < 1e-9
    out = st.plant.step(T)
    status = st.torque.distribution.info["status"]
    violations = {side: c.violated for side, c in out.contacts.items()}
    if heel_down_counts:
        assert status == "ok" and not any(violations.values()), (status, violations)
    else:
        assert status == "slack" and any(violations.values()), (status, violations)


def test_the_warm_daqp_workspace_solves_as_a_cold_start_and_drops_a_failed_state(rng):
    """DaqpSolver keeps one daqp.Model per problem shape, started from the last solve: along a
    drifting sequence of problems it finds what a cold solve finds; after an infeasible problem its
    workspace is replaced, and the next feasible problem is solved right."""
    import daqp
    from humanoid_gait.control.contact_distribution import DaqpSolver
    solver = DaqpSolver()
    n, m = 6, 30
    base_G = rng.normal(size=(m, n))
    L = rng.normal(size=(n, n))
    for k in range(40):
        drift = 0.02 * k
        G = base_G + drift * np.eye(m, n)
        H = L @ L.T + (1.0 + drift) * np.eye(n)
        g = rng.normal(size=n)
        h = rng.uniform(0.1, 1.0, m) - 0.05 * drift
        solved, x, _ = solver.solve(H, g, G, h)
        x_cold, _, flag, _ = daqp.solve(H, g, G, h)
        assert solved == (flag >= 1)
        if solved:
            np.testing.assert_allclose(x, x_cold, rtol=1e-9, atol=1e-9)
            assert (G @ x <= h + 1e-9).all()
    assert (m, n) in solver._models
    G = np.vstack([np.eye(n)[:1], -np.eye(n)[:1]])          # x0 <= -1 and -x0 <= -1: infeasible
    solved, _, _ = solver.solve(np.eye(n), np.zeros(n), G, np.array([-1.0, -1.0]))
    assert not solved and (2, n) not in solver._models
    solved, x, _ = solver.solve(np.eye(n), np.zeros(n), G, np.array([1.0, 1.0]))
    assert solved and np.allclose(x, 0.0)
