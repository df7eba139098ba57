"""The feasible gait's reference generator (gait/preview.py, gait/zmp_reference.py) and the thesis
preset (config/thesis.yaml)."""
import hashlib
from pathlib import Path

import numpy as np

from humanoid_gait.config import load_config
from humanoid_gait.gait.preview import CartTablePreview, nominal_segments, zmp_plan
from humanoid_gait.gait.reference import ReferenceGenerator
from humanoid_gait.gait.zmp_reference import DS_LABELS, SS_LABELS, PreviewReferenceGenerator
from humanoid_gait.model.phases import Phase
from humanoid_gait.sim import build_stage

REPO = Path(__file__).resolve().parents[1]
PLAN = {"t_ss": 0.4, "t_ds": 0.2, "step_length": 0.4, "d10": 0.2432, "zmp_heel": 0.3,
        "zmp_toe": 1.05, "ds_zmp_settle": 0.8}


def _walk(preview, steps=10):
    segs = nominal_segments(np.array([0.1, 0.08]), np.array([-0.3, -0.08]), 0.0, True,
                            np.array([0.0, 0.0]), PLAN, steps)
    n = int(round(steps * 0.6 / preview.dt))
    plan = zmp_plan(preview.dt * np.arange(n + preview.N + 1), segs)
    x0 = np.zeros((3, 2))
    x0[1, 0] = 0.68
    traj = preview.run(x0, plan, n)
    return plan[:n + 1], traj


def test_cart_table_zmp_tracks_its_plan():
    pc = CartTablePreview(0.79, 9.81, 0.01, 1.6)
    plan, traj = _walk(pc)
    zmp = pc.zmp(np.moveaxis(traj, 1, -1))
    err = np.abs(zmp - plan)[100:]               # after the start transient (1 s)
    assert err.max() < 0.01, err.max()
    # the mass centre walks at a near-constant speed (no 0.2 <-> 0.6 m/s swings)
    v = traj[100:, 1, 0]
    assert 0.55 < v.min() and v.max() < 0.8
    assert abs(v.mean() - PLAN["step_length"] / 0.6) < 0.02


def test_preview_gains_hold_a_constant_reference_anywhere():
    pc = CartTablePreview(0.8, 9.81, 0.01, 1.6)
    x0 = np.zeros((3, 1))
    x0[0] = 5.0
    traj = pc.run(x0, np.full((400, 1), 5.0), 200)
    assert np.abs(traj[:, 0, 0] - 5.0).max() < 1e-9   # the truncated tail is in the last gain


def test_zmp_plan_stays_on_the_feet():
    segs = nominal_segments(np.array([0.0, 0.08]), np.array([-0.4, -0.08]), 0.0, False,
                            np.array([0.3 * 0.2432, 0.08]), PLAN, 4)
    t = np.arange(0.0, 2.0, 0.01)
    z = zmp_plan(t, segs)
    ss = (t % 0.6) < 0.4 - 1e-9
    foot_x = 0.4 * np.floor(t / 0.6 + 1e-9)
    rel = z[ss, 0] - foot_x[ss]
    assert rel.min() >= 0.3 * 0.2432 - 1e-12 and rel.max() <= 1.05 * 0.2432 + 1e-12
    assert np.allclose(np.abs(z[ss, 1]), 0.08)
    order = np.random.default_rng(1).permutation(t.size)         # any order of the times
    np.testing.assert_array_equal(zmp_plan(t[order], segs), z[order])


def test_selector_fits_the_planned_phase_durations():
    """The DS -> SS distance comes from the plan (nominal_exit_gap), the swing path's duration from
    the touchdown height: on a run the phases last what the plan says (to a tick or two)."""
    from humanoid_gait.sim import Simulation
    cfg = load_config()
    sim = Simulation(cfg)
    d = sim.stages.selector.heel_o1_distance
    assert -0.1 < d < 0.0          # the CoM has passed the leading heel when the trailing foot lifts
    rec = sim.run(cycles=3)
    ph = rec["phase"]
    runs = np.diff(np.r_[0, np.flatnonzero(np.diff(ph)) + 1, len(ph)])[2:-1]   # after the start
    steps = [int(round(cfg["gait"]["t_ss"] / 0.01)), int(round(cfg["gait"]["t_ds"] / 0.01))]
    first = ph[np.r_[0, np.flatnonzero(np.diff(ph)) + 1]][2:-1]
    for phase, n in zip(first, runs):
        assert abs(n - steps[0 if phase % 2 else 1]) <= 3, (phase, n)


def test_preview_reference_outputs_and_continuity():
    cfg = load_config()
    ref = build_stage(cfg, "reference")
    plant = build_stage(cfg, "plant")
    assert isinstance(ref, PreviewReferenceGenerator)
    pts, vel = plant.key_points(), plant.key_point_velocities()
    r0 = ref.update(0.0, 0, pts, vel)
    assert r0.labels == DS_LABELS and np.isfinite(r0.p_des).all()
    r1 = ref.update(0.01, 0, pts, vel)
    r2 = ref.update(0.02, 1, pts, vel)             # a phase switch re-plans from the cart state
    assert r2.labels == SS_LABELS
    assert abs(r2.p_des[0] - r1.p_des[0]) < 0.02 and abs(r2.p_des[1] - r1.p_des[1]) < 0.01


def _digest(cfg):
    from humanoid_gait.sim import Simulation
    rec = Simulation(cfg).run(cycles=2)
    h = hashlib.sha256()
    for k in sorted(rec.rows):
        h.update(k.encode())
        h.update(np.ascontiguousarray(rec.rows[k]).tobytes())
    return rec, h.hexdigest()


def test_thesis_preset_selects_the_thesis_reference():
    cfg = load_config(REPO / "config" / "thesis.yaml")
    assert isinstance(build_stage(cfg, "reference"), ReferenceGenerator)
    assert cfg["gait"]["o1_height"] == 0.80 and cfg["gait"]["speed_ss"] == 0.2


def test_thesis_preset_reproduces_the_old_defaults_bit_for_bit():
    """10 cycles, Euler: the digest of the recorded physics signals taken before the feasible gait
    existed, with the then-default config/walker.yaml (the bags' digests: test_bag_digests.py)."""
    from humanoid_gait.sim import Simulation
    rec = Simulation(load_config(REPO / "config" / "thesis.yaml")).run(cycles=10)
    h = hashlib.sha256()
    for k in ("t", "phase", "q", "qd", "qdd", "u", "torques", "reactions", "ground", "points",
              "point_velocities", "ref_p", "ref_v", "ref_dt", "loop_error"):
        h.update(k.encode())
        h.update(np.ascontiguousarray(rec.rows[k]).tobytes())
    assert rec.n_ticks == 1109 and h.hexdigest()[:16] == "82052d985dbfcdd3"


def test_feasible_gait_two_cycles_in_order():
    rec, _ = _digest(load_config())
    assert rec.status == "ok" and rec.cycles == 2
    ph = rec["phase"]
    changes = [b for a, b in zip(ph[:-1], ph[1:]) if a != b]
    assert all((b - a) % 4 == 1 for a, b in zip([ph[0]] + changes[:-1], changes))
    assert np.abs(rec["points"][:, 0, 2] - load_config()["gait"]["o1_height"]).max() < 0.03


def test_plastic_impact_stops_the_foot_and_only_dissipates():
    from humanoid_gait.dynamics.kinematics import ChainKinematics
    from humanoid_gait.dynamics.impact import energy_capped, mass_matrix, plastic_impact
    from humanoid_gait.sim import Simulation
    sim = Simulation(load_config())
    sim.run(cycles=None, duration=0.5)                # into single support
    plant, model = sim.stages.plant, sim.stages.model
    assert plant.phase in (1, 3)
    chain = model.chain(plant.phase)
    kin = ChainKinematics(model, chain, plant.q, None, plant.root_origin)
    rng = np.random.default_rng(3)
    M = mass_matrix(model, kin)
    for _ in range(5):
        qd = rng.normal(size=chain.n)
        qd_plus, e_plus = plastic_impact(model, kin, qd)
        foot = chain.end
        heel = kin.point(foot, (0.0, 0.0, -model.params.a_ankle))
        J = np.vstack([kin.angular_jacobian(foot), kin.point_jacobian(foot, heel)])
        assert np.abs(J @ qd_plus).max() < 1e-9                 # the landing foot stands still
        assert e_plus <= 0.5 * qd @ M @ qd + 1e-12               # and energy was lost, not gained
        assert np.isclose(e_plus, 0.5 * qd_plus @ M @ qd_plus)
        capped = energy_capped(model, kin, qd, 0.5 * e_plus)
        assert np.isclose(0.5 * capped @ M @ capped, 0.5 * e_plus)


def test_preview_run_closed_form_equals_the_recursion():
    pc = CartTablePreview(0.7, 9.81, 0.01, 1.6)
    rng = np.random.default_rng(0)
    plan = np.cumsum(rng.normal(scale=0.01, size=(300, 2)), axis=0)
    x0 = rng.normal(size=(3, 2))
    got = pc.run(x0, plan, 120)
    x = x0.copy()
    for k in range(120):
        u = -(pc.K @ x) + pc.f @ plan[k + 1:k + 1 + pc.N]
        x = pc.A @ x + np.outer(pc.B, u)
        assert np.allclose(got[k + 1], x, rtol=0, atol=1e-9)


def _walk_and_measure(cfg, cycles=2):
    """Tick the default loop; per SS tick the stance contact, per DS entry the IK jumps and KE."""
    from humanoid_gait.dynamics.kinematics import ChainKinematics
    from humanoid_gait.dynamics.impact import mass_matrix
    from humanoid_gait.sim import build_stages
    st = build_stages(cfg)
    pl, model = st.plant, st.model
    ss, entries, done, prev = [], [], 0, pl.phase

    def energy():
        kin = pl.kinematics()
        qd = pl.qd[kin.chain.active]
        return 0.5 * qd @ mass_matrix(model, kin) @ qd
    while done < cycles and pl.t < 10:
        pts0, q0, e0 = pl.key_points(), pl.q.copy(), energy()
        phase = st.selector.select(pl.phase, pts0)
        if pl.set_phase(phase) and phase in (0, 2):
            entries.append((np.abs(pl.q - q0)[:10].max(), np.abs(pl.key_points() - pts0).max(),
                            energy() - e0))
        if phase == 0 and prev != 0:
            done += 1
        prev = phase
        pts, vel = pl.key_points(), pl.key_point_velocities()
        ref = st.reference.update(pl.t, phase, pts, vel)
        u = st.controller.command(phase, pl.q, pl.qd, ref, pts)
        out = pl.step(st.torque.compute(phase, pl.q, pl.qd, u))
        if phase in (1, 3):
            ss.append(out.contacts["left" if phase == 1 else "right"])
    return ss, entries


def test_feasible_gait_single_support_contact_and_flat_landing():
    ss, entries = _walk_and_measure(load_config(), cycles=2)
    inside = np.mean([c.cop_margin >= 0.0 for c in ss])
    assert inside >= 0.99, inside
    assert max(c.friction_demand for c in ss) <= 1.0
    assert max(c.yaw_demand for c in ss) <= 1.0
    assert len(entries) >= 3
    for joint_jump, point_jump, d_energy in entries[1:]:     # after the starting posture
        assert joint_jump <= 0.05 and point_jump <= 0.01     # the swing foot landed flat
        assert d_energy <= 0.0                                # heel strike only dissipates


def test_preview_reference_rates_are_the_paths_derivatives():
    """The references the compiled kernels give (kernels.ss_reference, ds_reference): the swing heel's
    and foot pitch's rates, and the pivoting heel's, are the derivatives of their paths in phase time
    (a central difference), the swing heel starts where it lifted off and the foot lands flat."""
    cfg = load_config()
    ref = build_stage(cfg, "reference")
    plant = build_stage(cfg, "plant")
    pts, vel = plant.key_points(), plant.key_point_velocities()
    ref.update(0.0, 1, pts, vel)
    start, start_v = ref.start, ref.start_velocity
    h = 1e-6
    t_ds, t_ss = ref.plan["t_ds"], ref.plan["t_ss"]
    cases = ((1, SS_LABELS[5:9], np.linspace(0.0, 0.8 * t_ss, 15)),
             (0, DS_LABELS[5:], np.linspace(0.0, t_ds - 2 * ref.dt_ds, 9)))
    for phase, labels, taus in cases:
        labels_all = SS_LABELS if phase == 1 else DS_LABELS
        cols = [labels_all.index(lab) for lab in labels]
        for tau in taus:
            lo, mid, hi = (ref.evaluate(t, phase, start, start_v) for t in (tau - h, tau, tau + h))
            assert mid.labels == labels_all
            rate = (hi.p_des - lo.p_des)[cols] / (2 * h)
            np.testing.assert_allclose(rate, mid.v_des[cols], rtol=1e-5, atol=1e-6)
            assert np.abs(mid.v_des[cols]).max() < 5.0
    first = ref.evaluate(-ref.dt_ss, 1, start, start_v)                   # s = 0: lift-off
    heel = [SS_LABELS.index(f"heel.{a}") for a in "xyz"]
    np.testing.assert_array_equal(first.p_des[heel], start[Phase.of(1).swing_heel])
    late = ref.evaluate(0.95 * t_ss, 1, start, start_v)
    assert late.p_des[SS_LABELS.index("foot.pitch")] == 0.0 and late.v_des[SS_LABELS.index("foot.pitch")] == 0.0
