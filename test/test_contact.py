"""The contact wrench conditions against a formulation we did not derive: a rectangle's wrench is
feasible exactly when four corner forces, each inside its friction pyramid, produce it (an LP)."""
import numpy as np
import pytest
from ros_support import REPO
from scipy.optimize import linprog

from humanoid_gait.dynamics.contact import (SupportRectangle, contact_state, local_wrench,
                                            support_rectangle, yaw_torque_bounds)

X, Y, MU = 0.12, 0.044, 0.6


def corner_forces_exist(f, tau, X, Y, mu) -> bool:
    """An LP: corner forces c_i (i = 4) with |c_ix|, |c_iy| <= mu c_iz that sum to f and whose
    moments about the centre sum to tau."""
    corners = [(-X, -Y), (X, -Y), (X, Y), (-X, Y)]
    A_eq = np.zeros((6, 12))
    for i, (px, py) in enumerate(corners):
        A_eq[0:3, 3 * i:3 * i + 3] = np.eye(3)
        # (px, py, 0) x (cx, cy, cz) = (py cz, -px cz, px cy - py cx)
        A_eq[3, 3 * i + 2] = py
        A_eq[4, 3 * i + 2] = -px
        A_eq[5, 3 * i + 0] = -py
        A_eq[5, 3 * i + 1] = px
    A_ub = []
    for i in range(4):
        for k in (0, 1):
            for sign in (1.0, -1.0):
                row = np.zeros(12)
                row[3 * i + k] = sign
                row[3 * i + 2] = -mu
                A_ub.append(row)
    bounds = [(None, None), (None, None), (0.0, None)] * 4
    res = linprog(np.zeros(12), A_ub=np.array(A_ub), b_ub=np.zeros(len(A_ub)), A_eq=A_eq,
                  b_eq=np.concatenate([f, tau]), bounds=bounds, method="highs")
    return res.status == 0


def closed_form_feasible(f, tau, X, Y, mu) -> bool:
    fx, fy, fz = f
    tmin, tmax = yaw_torque_bounds(f, tau, X, Y, mu)
    return bool(fz > 0 and abs(fx) <= mu * fz and abs(fy) <= mu * fz and abs(tau[0]) <= Y * fz
                and abs(tau[1]) <= X * fz and tmin <= tau[2] <= tmax)


def test_the_closed_form_agrees_with_the_corner_force_lp(rng):
    agree = feasible = 0
    n = 400
    for _ in range(n):
        fz = rng.uniform(50.0, 800.0)
        f = np.array([rng.uniform(-0.7, 0.7) * fz, rng.uniform(-0.7, 0.7) * fz, fz])
        tau = np.array([rng.uniform(-1.2, 1.2) * Y * fz, rng.uniform(-1.2, 1.2) * X * fz,
                        rng.uniform(-1.0, 1.0) * MU * (X + Y) * fz])
        lp = corner_forces_exist(f, tau, X, Y, MU)
        feasible += lp
        agree += lp == closed_form_feasible(f, tau, X, Y, MU)
    assert agree == n
    assert 0.1 * n < feasible < 0.9 * n          # both kinds were drawn


def test_a_centred_vertical_load_is_feasible_and_a_large_yaw_moment_is_not():
    rect = SupportRectangle(np.array([0.3, 0.08, 0.0]), np.array([1.0, 0.0]), X, Y)
    w = 549.36
    ok = contact_state(rect, [0.0, 0.0, w], [0.0, 0.0, 0.0], rect.centre, MU, 0.02 * w)
    assert ok.feasible and ok.cop_margin == pytest.approx(Y)
    assert ok.friction_demand == 0.0 and ok.yaw_demand == 0.0
    bound = MU * (X + Y) * w
    assert ok.tau_z_bounds == pytest.approx((-bound, bound))
    twist = contact_state(rect, [0.0, 0.0, w], [0.0, 0.0, 1.5 * bound], rect.centre, MU, 0.02 * w)
    assert twist.violated == "yaw" and twist.yaw_demand == pytest.approx(1.5)


def test_cop_margin_and_the_order_of_the_conditions():
    rect = support_rectangle([1.0, -0.08, 0.06], np.eye(3), 0.15, 0.15, 0.05)
    assert rect.centre == pytest.approx([1.15, -0.08, 0.0])
    w = 500.0
    outside = contact_state(rect, [0.0, 0.0, w], [0.0, 0.0, 0.0], [1.35, -0.08, 0.0], MU, 10.0)
    assert outside.violated == "cop" and outside.cop_margin == pytest.approx(-0.05)
    slip = contact_state(rect, [0.7 * w, 0.0, w], [0.0, 0.0, 0.0], rect.centre, MU, 10.0)
    assert slip.violated == "friction" and slip.friction_demand == pytest.approx(0.7 / MU)
    light = contact_state(rect, [0.0, 0.0, 5.0], [0.0, 0.0, 0.0], rect.centre, MU, 10.0)
    assert light.violated == "normal_force"


def test_the_wrench_is_moved_to_the_centre_and_turned_into_the_feet_frame():
    yaw = 0.3
    R = np.array([[np.cos(yaw), -np.sin(yaw), 0], [np.sin(yaw), np.cos(yaw), 0], [0, 0, 1]])
    rect = support_rectangle([0.0, 0.0, 0.06], R, 0.1, 0.1, 0.04)
    cop = rect.centre + R @ np.array([0.02, -0.01, 0.0])
    f_world = R @ np.array([30.0, -10.0, 400.0])
    f, tau = local_wrench(rect, f_world, [0.0, 0.0, 2.0], cop)
    assert f == pytest.approx([30.0, -10.0, 400.0])
    # tau = p x f + (0, 0, 2) with p = (0.02, -0.01, 0) in the rectangle's frame
    assert tau == pytest.approx(np.cross([0.02, -0.01, 0.0], [30.0, -10.0, 400.0]) + [0, 0, 2.0])
    st = contact_state(rect, f_world, [0.0, 0.0, 2.0], cop, MU, 1.0)
    assert st.cop_margin == pytest.approx(0.03)


def contact_run(cfg, cycles=2, **contact):
    from humanoid_gait.sim import Simulation
    run_cfg = {**cfg, "contact": {**cfg["contact"], **contact}}
    return Simulation(run_cfg).run(cycles=cycles)


def test_every_foot_in_contact_is_checked_every_tick(cfg):
    from humanoid_gait.model.phases import is_double_support
    rec = contact_run(cfg)
    in_contact = ~np.isnan(rec["contact"][:, :, 0])
    expected = np.array([2 if is_double_support(p) else 1 for p in rec["phase"]])
    assert (in_contact.sum(axis=1) == expected).all()
    # the checked normal forces are the plant's ground forces
    ground_fz = np.where(rec["ground"][:, :, 9] > 0, rec["ground"][:, :, 2], np.nan)
    assert np.allclose(rec["contact"][:, :, 0], ground_fz, equal_nan=True, rtol=0, atol=1e-9)
    # the recorded support rectangle gives back the recorded margin of the recorded CoP
    from humanoid_gait.dynamics.contact import contact_state, rectangle_from_row
    k, side = 50, 0
    row = rec["contact"][k, side]
    g = rec["ground"][k, side]
    again = contact_state(rectangle_from_row(row), g[0:3], g[3:6], g[6:9], cfg["contact"]["mu"], 0.0)
    assert again.cop_margin == pytest.approx(row[3], abs=1e-12)


@pytest.mark.parametrize("preset", ["walker", "thesis"])
def test_the_plants_compiled_contact_rows_are_the_definitions(preset):
    """The rows the plant records come from one kernel (kernels.contact_rows); they equal
    contact_rows(ContactModel.evaluate(...)), the definition, over SS, DS on the pivot's whole sole
    and on its toe pad, to the last bits (math.hypot may differ in one ulp), violations included."""
    from humanoid_gait.config import load_config
    from humanoid_gait.dynamics.contact import FIELDS, contact_rows
    from humanoid_gait.model.phases import is_double_support
    from humanoid_gait.sim import build_stages, tick_once
    st = build_stages(load_config(REPO / "config" / f"{preset}.yaml"))
    width = FIELDS.index("area_half_length")
    seen, codes = set(), set()
    for _ in range(500):
        phase, *_rest, T = tick_once(st)
        out = st.plant.step(T)
        got, want = out.contact_rows, contact_rows(out.contacts)
        assert got.shape == want.shape and np.array_equal(np.isnan(got), np.isnan(want))
        np.testing.assert_allclose(got, want, rtol=1e-13, atol=1e-15)
        assert np.array_equal(got[:, 6], want[:, 6], equal_nan=True)
        if is_double_support(phase):
            seen.add(tuple(np.round(got[:, width][~np.isnan(got[:, width])], 6)))
        codes.update(got[:, 6][~np.isnan(got[:, 6])].tolist())
    assert len({x for pair in seen for x in pair}) == 2 or preset == "thesis"   # soles and toe pads
    if preset == "thesis":
        assert len(codes) > 1                           # feasible and violated rows both compared


def test_check_fail_stops_at_the_first_violation_with_the_record_complete():
    from humanoid_gait.config import load_config
    from humanoid_gait.dynamics.contact import CONDITIONS
    cfg = load_config(REPO / "config" / "thesis.yaml")     # infeasible: the default holds every condition
    report = contact_run(cfg)
    bad = np.argwhere(report["contact"][:, :, 6] > 0)
    tick, foot = bad[0]
    failed = contact_run(cfg, check="fail")
    assert failed.status == "failed"
    side = ("left", "right")[foot]
    condition = CONDITIONS[int(report["contact"][tick, foot, 6]) - 1]
    assert f"tick {tick}," in failed.message and f"{side} foot" in failed.message and condition in failed.message
    assert failed.n_ticks == tick + 1                     # the violating tick is recorded
    assert np.array_equal(failed["q"], report["q"][:tick + 1])


def test_check_off_evaluates_nothing(cfg):
    rec = contact_run(cfg, check="off")
    assert np.isnan(rec["contact"]).all()


def test_the_summary_counts_load_steps_at_touchdown_and_lift_off():
    from humanoid_gait.dynamics.contact import FIELDS, summarize_contacts
    rows = np.full((4, 2, len(FIELDS)), np.nan)
    area = [0.0, 0.0, 0.0, 0.1, 0.04]
    rows[:, 0] = [500.0, 0.0, 0.0, 0.01, 0.1, 0.1, 0] + area    # left loaded throughout
    rows[1:3, 1] = [100.0, 0.0, 0.0, -0.01, 0.1, 0.1, 2] + area  # right touches down at 100 N, CoP outside
    out = summarize_contacts([0, 0, 0, 0], rows, 500.0, ("LDS",))
    assert out["max_load_change_bw_per_tick"] == pytest.approx(0.2)   # right: 0 -> 100 N at touchdown
    p = out["per_phase"]["LDS"]
    assert p["contact_ticks"] == 6 and p["cop_inside_fraction"] == pytest.approx(4 / 6)
    assert p["min_cop_margin_m"] == pytest.approx(-0.01) and out["first_violation_tick"] == 1


def test_a_rising_pivot_heel_carries_nothing_behind_the_toe_joint(cfg):
    """Rigid unilateral contact: a heel leaving the ground can carry no load. On every double-support
    tick of a default run the pivoting foot's support is its whole sole only while its heel rests on
    the ground, and once the heel rises its CoP lies on the toe pad, ahead of the toe joint."""
    from humanoid_gait.dynamics.contact import FIELDS, HEEL_REST_SPEED
    from humanoid_gait.model.phases import Phase
    rec = contact_run(cfg)
    h = cfg["phase_selector"]["heel_contact_height"]
    half = FIELDS.index("area_half_length")
    checked = {"sole": 0, "toe pad": 0}
    for k, ph in enumerate(rec["phase"]):
        phase = Phase.of(int(ph))
        if not phase.double_support:
            continue
        z = rec["points"][k, phase.swing_heel, 2]
        vz = rec["point_velocities"][k, phase.swing_heel, 2]
        row = rec["contact"][k, ("left", "right").index(phase.swing_side)]
        resting = z <= h and vz <= HEEL_REST_SPEED
        on_sole = row[half] > 0.1                 # the sole's half-length, not the toe pad's (~0.02 m)
        assert on_sole == resting, (k, z, vz, row[half])
        checked["sole" if on_sole else "toe pad"] += 1
        if not resting:
            assert row[3] >= 0.0, (k, z, vz, row[3])          # on the toe pad
    assert checked["sole"] > 0 and checked["toe pad"] > checked["sole"], checked


def test_the_heel_rise_must_start_within_double_support():
    from humanoid_gait.config import ConfigError, load_config
    with pytest.raises(ConfigError, match=r"gait.heel_rise_delay = 0.3: expected less than gait.t_ds"):
        load_config(None, {"gait.heel_rise_delay": 0.3})
