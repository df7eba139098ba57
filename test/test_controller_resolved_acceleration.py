"""Resolved-acceleration controller: walks like the OPC (test_gait.check_gait), keeps the
double-support loop closed at acceleration level, and its pieces do what they claim."""
from pathlib import Path

import numpy as np
import pytest
import yaml

from humanoid_gait.control.opc import loop_acceleration_terms, root_origin_from_points
from humanoid_gait.control.outputs import controlled_point_terms
from humanoid_gait.control.resolved_acceleration import DEFAULTS, ResolvedAccelerationController, damped_solve
from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.gait.reference import Reference
from humanoid_gait.sim import Simulation, build_stages, tick_once
from test_gait import check_gait

WALKER_YAML = Path(__file__).resolve().parents[1] / "config" / "walker.yaml"


def make(model, cfg, **section):
    return ResolvedAccelerationController(model, section, cfg["simulation"]["rank_tolerance"],
                                          tick_period=cfg["simulation"]["dt"])


def test_defaults_match_the_config_file():
    doc = yaml.safe_load(WALKER_YAML.read_text())
    section = doc["/**"]["ros__parameters"]["resolved_acceleration"]
    assert set(section) == set(DEFAULTS)
    for key, value in DEFAULTS.items():
        assert section[key] == value, key


def test_section_errors_name_the_key(model, cfg):
    with pytest.raises(ValueError, match="unknown key.*kp_swing"):
        make(model, cfg, kp_swing=[1.0])
    with pytest.raises(ValueError, match="kp_ds: expected 7 numbers"):
        make(model, cfg, kp_ds=[1.0] * 6)


@pytest.mark.parametrize("cycles", [2, 10])
def test_walks_with_the_gait_checks(model, cfg, cycles):
    ctl = make(model, cfg)
    rec = Simulation(cfg, controller=ctl).run(cycles=cycles)
    check_gait(rec, cfg, cycles, f"resolved acceleration, {cycles} cycles")
    assert rec["loop_error"].max() < 1e-9


def test_double_support_command_satisfies_the_loop_closure(model, cfg):
    ctl = make(model, cfg)
    st = build_stages(cfg, controller=ctl)
    checked = 0
    for _ in range(60):                                  # LDS, LSS, into RDS
        phase, pts, vel, ref, u, T = tick_once(st)
        if phase in (0, 2):
            chain = model.chain(phase)
            kin = ChainKinematics(model, chain, st.plant.q, st.plant.qd,
                                  root_origin_from_points(model, phase, pts))
            Phi, rhs = loop_acceleration_terms(kin)
            assert np.abs(Phi @ u[chain.active] - rhs).max() < 1e-8 * (1 + np.abs(rhs).max())
            inactive = np.setdiff1d(np.arange(12), chain.active)
            assert np.all(u[inactive] == 0.0)
            checked += 1
        st.plant.step(T)
    assert checked > 10


def test_damped_solve_is_pseudo_inverse_plus_null_space(rng):
    A = rng.normal(size=(4, 7))
    b = rng.normal(size=4)
    z_post = rng.normal(size=7)
    z = damped_solve(A, b, 1e-8, z_post)
    np.testing.assert_allclose(A @ z, b, atol=1e-8)                   # task met
    N = np.eye(7) - np.linalg.pinv(A) @ A
    np.testing.assert_allclose(z - np.linalg.pinv(A) @ b, N @ z_post, atol=1e-7)
    z0 = damped_solve(A, b, 0.5, np.zeros(7))                         # damping shrinks
    lam = 0.5
    expected = A.T @ np.linalg.solve(A @ A.T + lam ** 2 * np.eye(4), b)
    np.testing.assert_allclose(z0, expected, atol=1e-12)


def test_feedforward_is_the_reference_velocity_difference(model, cfg):
    ctl = make(model, cfg)
    dt_tick = cfg["simulation"]["dt"]
    labels = tuple(f"x{i}" for i in range(9))
    r1 = Reference(1, labels, np.zeros(9), np.arange(9.0), 0.02)
    r2 = Reference(1, labels, np.zeros(9), np.arange(9.0) * 1.5, 0.02)
    np.testing.assert_array_equal(ctl.feedforward_acceleration(1, r1), np.zeros(9))
    np.testing.assert_allclose(ctl.feedforward_acceleration(1, r2), np.arange(9.0) * 0.5 / dt_tick)
    r3 = Reference(2, labels[:7], np.zeros(7), np.ones(7), 0.05)          # new phase: no history
    np.testing.assert_array_equal(ctl.feedforward_acceleration(2, r3), np.zeros(7))


def test_on_reference_with_zero_error_commands_the_feedforward(model, cfg):
    """If the walker is exactly where the reference (moved back to t) says, with its velocity,
    the commanded task acceleration J u + Jdot qd equals a_ff on the controlled directions."""
    st = build_stages(cfg)
    for _ in range(40):                                  # into LSS
        phase, pts, vel, ref, u, T = tick_once(st)
        st.plant.step(T)
    phase = st.plant.phase
    assert phase == 1
    q, qd = st.plant.q, st.plant.qd
    pts = st.plant.key_points()
    kin = ChainKinematics(model, model.chain(phase), q, qd, root_origin_from_points(model, phase, pts))
    pos, vel, J, bias = controlled_point_terms(model, kin, False)
    a_ff = np.array([0.1, 0.0, 0.0, 0.5, 0.0, -0.2, 0.1, 0.0, 0.0])
    dt, tick = 0.02, cfg["simulation"]["dt"]
    v_prev = vel + a_ff * dt - a_ff * tick             # so that (v* - v_prev) / tick = a_ff
    ctl = make(model, cfg, damping=1e-7, kp_posture=0.0, kd_posture=0.0)
    labels = tuple(f"x{i}" for i in range(9))
    ctl.feedforward_acceleration(phase, Reference(phase, labels, pos, v_prev, dt))
    v_star = vel + a_ff * dt                           # reference at t + dt of this state
    p_star = pos + vel * dt + 0.5 * a_ff * dt * dt
    u = ctl.command(phase, q, qd, Reference(phase, labels, p_star, v_star, dt), pts)
    a = J @ u[model.chain(phase).active] + bias
    # O1/G1 rows are dependent (|G1 - O1| = c1): compare on the task's row space only
    U, sv, _ = np.linalg.svd(J)
    rows = U[:, sv > 1e-6 * sv[0]]
    np.testing.assert_allclose(rows.T @ a, rows.T @ a_ff, atol=1e-4)
