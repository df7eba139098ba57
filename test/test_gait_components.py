"""Phase selector rules, reference paths, inverse kinematics and the re-initialisation."""
import numpy as np
import pytest

from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.dynamics.loop import closure_residual
from humanoid_gait.gait.phase_selector import PhaseSelector
from humanoid_gait.gait.reference import ReferenceGenerator
from humanoid_gait.dynamics.reinit import UnreachablePosture, leg_ik, reinitialise
from humanoid_gait.model.names import KEY_POINTS
from humanoid_gait.sim import Simulation

I = {n: i for i, n in enumerate(KEY_POINTS)}


def points(o1x, left_heel, right_heel):
    pts = np.zeros((6, 3))
    pts[I["O1"]] = [o1x, 0.0, 0.8]
    pts[I["A10"]] = left_heel
    pts[I["A11"]] = right_heel
    return pts


@pytest.mark.parametrize("pts,current,expected", [
    # rule 1: left heel down, ahead of the right heel and > 2 cm ahead of O1 -> LDS
    (points(0.0, [0.10, 0.08, 0.0], [-0.10, -0.08, 0.0005]), 3, 0),
    # rule 2: O1 within 2 cm of the left heel, right heel up -> LSS
    (points(0.09, [0.10, 0.08, 0.0], [-0.10, -0.08, 0.01]), 0, 1),
    # rule 3: right heel down, ahead, > 2 cm ahead of O1 -> RDS
    (points(0.10, [0.10, 0.08, 0.0], [0.30, -0.08, 0.0008]), 1, 2),
    # rule 4: O1 within 2 cm of the right heel, left heel up -> RSS
    (points(0.29, [0.10, 0.08, 0.02], [0.30, -0.08, 0.0]), 2, 3),
    # no rule holds (right heel still behind, O1 past the left heel): keep the phase
    (points(0.12, [0.10, 0.08, 0.0], [0.05, -0.08, 0.0]), 1, 1),
])
def test_phase_selector_rules(pts, current, expected):
    assert PhaseSelector(0.001, 0.02).select(current, pts) == expected


def test_phase_selector_thresholds_are_configurable():
    pts = points(0.0, [0.10, 0.08, 0.003], [-0.10, -0.08, 0.0])
    assert PhaseSelector(0.001, 0.02).select(3, pts) == 3      # left heel 3 mm up: swinging
    assert PhaseSelector(0.005, 0.02).select(3, pts) == 0      # within 5 mm: down
    pts = points(0.07, [0.10, 0.08, 0.0], [-0.10, -0.08, 0.01])
    assert PhaseSelector(0.001, 0.02).select(0, pts) == 0
    assert PhaseSelector(0.001, 0.05).select(0, pts) == 1


@pytest.fixture
def reference(cfg, model):
    return ReferenceGenerator(cfg["gait"], cfg["opc"], model.params.c_hat)


def test_swing_heel_path_is_smooth_high_enough_and_lands_softly(cfg, reference):
    g = cfg["gait"]
    start = points(0.0, [0.10, 0.08, 0.0], [-0.10, -0.08, 0.012])
    vel = np.zeros((6, 3))
    vel[I["A11"]] = [0.05, 0.0, 0.03]
    vel[I["O1"]] = [0.2, 0.0, 0.0]
    dt = cfg["opc"]["dt_ss"]
    T_swing = g["swing_advance"] / g["speed_ss"]
    taus = np.arange(-dt, T_swing + 0.2, 1e-4)
    refs = [reference.evaluate(t, 1, start, vel) for t in taus]
    heel = np.array([r.p_des[3:6] for r in refs])
    heel_v = np.array([r.v_des[3:6] for r in refs])
    # starts where the heel is, moving as it moves
    np.testing.assert_allclose(heel[0], start[I["A11"]], atol=1e-12)
    np.testing.assert_allclose(heel_v[0], vel[I["A11"]], atol=1e-12)
    # v_des is the derivative of p_des
    np.testing.assert_allclose(np.gradient(heel, taus, axis=0)[1:-1], heel_v[1:-1], atol=2e-3)
    assert heel[:, 2].max() == pytest.approx(g["swing_height"], abs=0.01)   # lift-off terms add mm
    assert heel[-1, 0] - heel[0, 0] == pytest.approx(g["step_length"], abs=1e-9)
    assert heel[-1, 2] == pytest.approx(-g["touchdown_depth"], abs=1e-12)
    np.testing.assert_allclose(heel_v[-1], 0.0, atol=1e-12)
    # where the path reaches the 1 mm contact height it moves down slowly
    k = np.flatnonzero(heel[:, 2] <= 0.001)[0]
    assert abs(heel_v[k, 2]) < 0.08


def test_o1_reference_blends_into_the_line(cfg, reference):
    start = points(0.3, [0.40, 0.08, 0.0], [0.2, -0.08, 0.01])
    start[I["O1"]] = [0.3, 0.004, 0.79]
    start[I["G1"]] = start[I["O1"]] + [0.01, 0.0, 0.15]
    vel = np.zeros((6, 3))
    vel[I["O1"]] = [0.6, 0.0, 0.0]
    ref0 = reference.evaluate(-cfg["opc"]["dt_ss"], 1, start, vel)     # at the start itself
    np.testing.assert_allclose(ref0.p_des[0:3], start[I["O1"]], atol=1e-12)
    np.testing.assert_allclose(ref0.p_des[6:9], start[I["G1"]], atol=1e-12)
    assert ref0.v_des[0] == pytest.approx(0.6)
    late = reference.evaluate(1.0, 1, start, vel)
    np.testing.assert_allclose(late.p_des[1:3], [0.0, cfg["gait"]["o1_height"]], atol=1e-12)
    np.testing.assert_allclose(late.p_des[6:9] - late.p_des[0:3], [0, 0, reference.c_hat], atol=1e-12)
    assert late.v_des[0] == pytest.approx(cfg["gait"]["speed_ss"])
    ds = reference.evaluate(1.0, 0, start, vel)
    assert ds.v_des[0] == pytest.approx(cfg["gait"]["speed_ds"])
    assert ds.dt == cfg["opc"]["dt_ds"] and late.dt == cfg["opc"]["dt_ss"]


def test_leg_ik_reaches_the_ankle_with_the_foot_flat(model, rng):
    p = model.params
    chain = model.chain("LSS")
    for _ in range(20):
        roll = rng.uniform(-0.1, 0.1)
        hip = np.array([0.0, p.a1_half * np.cos(roll), 0.8 + p.a1_half * np.sin(roll)])
        ankle = np.array([rng.uniform(-0.15, 0.15), rng.uniform(0.0, 0.15), p.a_ankle])
        sol = leg_ik(model, hip, ankle, roll, "left")
        q = np.zeros(12)
        for k, v in sol.items():
            q[k - 2] = v
        assert q[4] > 0                                    # knee flexes backwards (sigma = +1)
        # walk the left leg down from the HAT by forward kinematics of the LSS chain
        kin = ChainKinematics(model, chain, q, None, ankle)
        np.testing.assert_allclose(kin.origin(2), hip, atol=1e-12)   # hip where asked
        R1 = kin.rotation(1)
        np.testing.assert_allclose(R1[1:, 1:], [[np.cos(roll), -np.sin(roll)],
                                                [np.sin(roll), np.cos(roll)]], atol=1e-12)


def test_leg_ik_reports_an_unreachable_posture(model):
    p = model.params
    with pytest.raises(UnreachablePosture, match="left leg cannot reach"):
        leg_ik(model, np.array([0, p.a1_half, 0.95]), np.array([0, p.a1_half, p.a_ankle]), 0.0, "left")


def test_reinitialisation_closes_the_loop_and_keeps_the_pelvis(model):
    o1 = np.array([0.05, 0.01, 0.79])
    v_o1 = np.array([0.3, 0.02, -0.01])
    omega1 = np.array([0.05, -0.1, 0.0])
    q, qd, root, toe, err = reinitialise(model, "RDS", o1, 0.02, np.array([0.15, -0.08, 0]),
                                         np.array([-0.1, 0.08, 0]), v_o1, omega1)
    chain = model.chain("RDS")
    kin = ChainKinematics(model, chain, q, qd, root)
    np.testing.assert_allclose(kin.origin(1), o1, atol=1e-12)
    assert np.linalg.norm(closure_residual(kin, toe)) < 1e-12 and err < 1e-12
    assert q[10] == 0.0                                    # left toe flat at the entry
    # velocities: the loop is respected and the HAT twist is the least-squares match
    Phi = np.vstack([kin.angular_jacobian(chain.end),
                     kin.point_jacobian(chain.end, kin.origin(chain.end))])
    assert np.linalg.norm(Phi @ qd[chain.active]) < 1e-10
    v = kin.point_velocity(1, kin.origin(1))
    assert np.linalg.norm(v - v_o1) < 0.02


def test_leaving_double_support_keeps_the_joint_state(cfg):
    sim = Simulation(cfg)
    rec = sim.run(cycles=None, duration=0.05)
    plant = sim.stages.plant
    assert rec.status == "ok" and plant.phase == 0
    q, qd = plant.q.copy(), plant.qd.copy()
    pts = plant.key_points()
    assert plant.set_phase(1)
    keep = [i for i in range(12) if i != 11]              # the right toe is unused in LSS
    np.testing.assert_array_equal(plant.q[keep], q[keep])
    np.testing.assert_array_equal(plant.qd[keep], qd[keep])
    np.testing.assert_allclose(plant.key_points(), pts, atol=1e-12)


def test_entering_double_support_keeps_the_pelvis(cfg):
    rec = Simulation(cfg).run(cycles=1)
    ph, pts, vel = rec["phase"], rec["points"], rec["point_velocities"]
    dt = cfg["simulation"]["dt"]
    entries = [k for k in range(1, len(ph)) if ph[k] != ph[k - 1] and ph[k] in (0, 2)]
    assert entries
    for k in entries:
        predicted = pts[k - 1, 0] + dt * vel[k - 1, 0]
        assert np.linalg.norm(pts[k, 0] - predicted) < 2e-4      # O1 goes on (IK keeps it)
        heel = I["A11"] if ph[k] == 2 else I["A10"]
        assert pts[k, heel, 2] == 0.0                           # the landing foot is flat


def test_double_support_opc_reduces_to_the_thesis_two_step_solution(cfg):
    """With the pivot-leg weights -> 0, no push-off term and a regular loop, the constrained
    DS OPC equals the thesis's literal version (flat-leg OPC, then the 6 x 6 closure)."""
    import copy

    from humanoid_gait.control.opc import OptimalPredictiveController, loop_acceleration_terms
    from humanoid_gait.sim import build_stages, tick_once

    st = build_stages(cfg)
    for _ in range(5):                                   # a moving DS state
        *_, T = tick_once(st)
        st.plant.step(T)
    pts = st.plant.key_points()
    ref = st.reference.update(st.plant.t, 0, pts, st.plant.key_point_velocities())
    opc = copy.deepcopy(cfg["opc"])
    opc.update(s_ds_pivot=[1e-14] * 6, h_ds_heel=0.0, r_ds_heel=0.0)
    u_c = OptimalPredictiveController(st.model, opc).command(0, st.plant.q, st.plant.qd, ref, pts)
    opc["ds_mode"] = "thesis"
    u_t = OptimalPredictiveController(st.model, opc).command(0, st.plant.q, st.plant.qd, ref, pts)
    np.testing.assert_allclose(u_c, u_t, rtol=1e-6, atol=1e-6)
    kin = ChainKinematics(st.model, st.model.chain(0), st.plant.q, st.plant.qd,
                          st.plant.root_origin)
    Phi, rhs = loop_acceleration_terms(kin)
    idx = st.model.chain(0).active
    assert np.linalg.norm(Phi @ u_t[idx] - rhs) < 1e-8
