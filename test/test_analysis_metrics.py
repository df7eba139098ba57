"""Metrics from per-tick arrays equal the same quantities computed here from the raw arrays,
and the tracking comparison honours the t + Delta t timing of the references."""
import csv
import json

import numpy as np
import pytest

from humanoid_gait.analysis.metrics import (REF_LABELS, compute_metrics, phase_runs,
                                            tracking_errors, write_metrics_json, write_ticks_csv)
from humanoid_gait.model.names import JOINT_NAMES, KEY_POINTS
from humanoid_gait.sim import Simulation


@pytest.fixture(scope="module")
def run(cfg):
    rec = Simulation(cfg).run(cycles=2)
    assert rec.status == "ok", rec.message
    return rec


@pytest.fixture(scope="module")
def metrics(run, model):
    return compute_metrics(run.rows, model.params.total_mass, model.params.gravity)


def test_torque_work_and_cost_of_transport(run, metrics, model):
    t, T, qd = run["t"], run["torques"], run["qd"]
    for j, name in enumerate(JOINT_NAMES):
        assert metrics["torque_Nm"][name]["rms"] == pytest.approx(np.sqrt(np.mean(T[:, j] ** 2)))
        assert metrics["torque_Nm"][name]["peak"] == pytest.approx(np.abs(T[:, j]).max())
    power = np.einsum("kj,kj->kj", T, qd)
    w_abs = sum(np.trapezoid(np.abs(power[:, j]), t) for j in range(12))
    w_pos = sum(np.trapezoid(np.clip(power[:, j], 0, None), t) for j in range(12))
    assert metrics["work"]["mechanical_work_J"] == pytest.approx(w_abs, rel=1e-12)
    assert metrics["work"]["positive_work_J"] == pytest.approx(w_pos, rel=1e-12)
    assert 0 < w_pos <= w_abs
    o1 = KEY_POINTS.index("O1")
    d = run["points"][-1, o1, 0] - run["points"][0, o1, 0]
    assert metrics["distance_m"] == pytest.approx(d)
    assert metrics["speed_m_s"] == pytest.approx(d / (t[-1] - t[0]))
    m, g = model.params.total_mass, model.params.gravity
    assert metrics["work"]["cost_of_transport"] == pytest.approx(w_pos / (m * g * d))


def test_steps_cadence_and_phase_durations(run, metrics, cfg):
    t, ph, pts = run["t"], run["phase"], run["points"]
    dt = t[1] - t[0]
    strikes = [k for k in range(1, len(ph)) if ph[k] in (0, 2) and ph[k] != ph[k - 1]]
    heel = [KEY_POINTS.index("A10") if ph[k] == 0 else KEY_POINTS.index("A11") for k in strikes]
    x = [pts[0, KEY_POINTS.index("A10"), 0]] + [pts[k, h, 0] for k, h in zip(strikes, heel)]
    times = np.diff([t[0]] + [t[k] for k in strikes])
    steps = metrics["steps"]
    np.testing.assert_allclose(steps["step_lengths_m"], np.diff(x))
    assert steps["heel_strikes"] == len(strikes) == 3            # LDS start, RDS, LDS, RDS
    assert steps["cadence_steps_per_min"] == pytest.approx(60.0 / times.mean())
    g = cfg["gait"]                                 # the planned step, feasible gait or thesis
    step = g["footstep_length"] if g["reference"] == "preview" else 0.5 * g["step_length"]
    assert step - 0.05 < steps["step_length_m"] < step + 0.05
    seq = metrics["phases"]["sequence"]
    assert [s["phase"] for s in seq] == ["LDS", "LSS", "RDS", "RSS"] * 2
    assert sum(s["duration_s"] for s in seq) == pytest.approx(t[-1] - t[0] + dt)
    assert sum(s["ticks"] for s in seq) == len(t)
    lss = [s["duration_s"] for s in seq if s["phase"] == "LSS"]
    assert metrics["phases"]["mean_duration_s"]["LSS"] == pytest.approx(np.mean(lss))


def test_loop_closure_error_is_over_double_support(run, metrics):
    ds = np.isin(run["phase"], (0, 2))
    assert metrics["loop_closure_error_m"]["max"] == pytest.approx(run["loop_error"][ds].max())
    assert metrics["loop_closure_error_m"]["max"] < 1e-9


def synthetic_rows(offset):
    """O1/G1/heels moving at constant velocity; references = actual at t + dt plus `offset`."""
    dt_tick = 0.01
    t = np.arange(0.0, 1.0, dt_tick)
    phase = np.where(t < 0.3, 0, np.where(t < 0.7, 1, 2))
    ref_dt = np.where(np.isin(phase, (0, 2)), 0.05, 0.02)
    vel = np.array([[0.3, 0.0, 0.0], [0.3, 0.01, 0.0], [0.0, 0.0, 0.0], [0.5, 0.0, 0.1],
                    [0.0, 0.0, 0.0], [0.5, 0.0, 0.1]])
    start = np.array([[0, 0, 0.8], [0, 0, 0.95], [0.1, 0.08, 0], [-0.1, -0.08, 0.0],
                      [0.34, 0.08, 0], [0.14, -0.08, 0]])
    points = start[None] + t[:, None, None] * vel[None]
    target = t + ref_dt
    at_target = start[None] + target[:, None, None] * vel[None]
    heel = np.where(phase == 2, KEY_POINTS.index("A10"), KEY_POINTS.index("A11"))
    ref_p = np.concatenate([at_target[:, 0], at_target[np.arange(len(t)), heel],
                            at_target[:, 1]], axis=1) + offset
    ds = np.isin(phase, (0, 2))
    ref_p[ds, 3] = np.nan
    ref_p[ds, 4] = 0.0                 # an old layout's zero must not count either
    return {"t": t, "phase": phase, "points": points, "ref_p": ref_p, "ref_dt": ref_dt}


def test_tracking_compares_at_t_plus_dt():
    offset = np.array([1e-3, -2e-3, 3e-3, 4e-3, -5e-3, 6e-3, 7e-3, 8e-3, -9e-3])
    rows = synthetic_rows(offset)
    err = tracking_errors(rows)
    ds = np.isin(rows["phase"], (0, 2))
    # each run drops the ticks whose t + dt lies past its last tick
    comparable = np.zeros(len(rows["t"]), bool)
    for _, a, b in phase_runs(rows["phase"]):
        comparable[a:b] = rows["t"][a:b] + rows["ref_dt"][a:b] <= rows["t"][b - 1] + 1e-9
    for j, lab in enumerate(REF_LABELS):
        valid = comparable & ~(ds & (j in (3, 4)))
        np.testing.assert_allclose(err[valid, j], -offset[j], atol=1e-12, err_msg=lab)
        assert np.all(np.isnan(err[~valid, j])), lab
    m = compute_metrics(rows, mass=56.0)["tracking_m"]
    for j, lab in enumerate(REF_LABELS):
        assert m["all"][lab]["rms"] == pytest.approx(abs(offset[j]))
        assert m["all"][lab]["peak"] == pytest.approx(abs(offset[j]))
    assert m["double_support"]["heel.x"]["n"] == 0
    assert m["single_support"]["heel.x"]["n"] == np.count_nonzero(comparable & ~ds)


def test_one_definition_for_sim_and_analyze(run, metrics):
    """sim's summary reports the very numbers analyze does (runner.metrics), and a tracking error is
    actual minus the reference for the same instant: tick j's reference is for t_j + dt_j."""
    from humanoid_gait.sim import summarize
    s = summarize(run)
    assert s["tracking_rms_m"]                       # the feasible gait compares O1.z and the heel
    for lab in REF_LABELS:
        assert s["tracking_rms_m"].get(lab) == metrics["tracking_m"]["all"][lab]["rms"], lab
    assert s["distance_m"] == metrics["distance_m"] and s["speed_m_s"] == metrics["speed_m_s"]
    assert s["duration_s"] == metrics["duration_s"] == run["t"][-1] - run["t"][0]
    assert s["peak_torque_Nm"] == {n: v["peak"] for n, v in metrics["torque_Nm"].items()}
    err = tracking_errors(run.rows)
    o1x = REF_LABELS.index("O1.z")                   # compared in every phase of both gaits
    compared = np.flatnonzero(np.isfinite(err[:, o1x]))
    # every tick but the first dt of each phase (no reference of that phase is for those instants)
    lead = {ph: int(round(run["ref_dt"][a] / 0.01)) for ph, a, _ in phase_runs(run["phase"])}
    assert compared.size == sum(max(b - a - lead[ph], 0) for ph, a, b in phase_runs(run["phase"]))
    for j in compared[::17]:
        k = j + int(round(run["ref_dt"][j] / 0.01))
        assert run["phase"][k] == run["phase"][j]
        assert err[j, o1x] == run["points"][k, KEY_POINTS.index("O1"), 2] - run["ref_p"][j, o1x]


def test_json_and_csv(run, metrics, tmp_path):
    path = write_metrics_json(metrics, tmp_path / "m" / "metrics.json")
    back = json.loads(path.read_text())
    assert back["work"]["positive_work_J"] == pytest.approx(metrics["work"]["positive_work_J"])
    assert "NaN" not in path.read_text()
    csv_path = write_ticks_csv(run.rows, tmp_path / "ticks.csv", run.reaction_labels)
    with open(csv_path) as f:
        table = list(csv.reader(f))
    header, body = table[0], table[1:]
    assert len(body) == run.n_ticks
    assert len(set(header)) == len(header)
    for col, expect in (("torques.theta8", run["torques"][:, 6]),
                        ("points.G1.z", run["points"][:, 1, 2]),
                        ("ground.right.fz", run["ground"][:, 1, 2]),
                        (f"reactions.{run.reaction_labels[3]}", run["reactions"][:, 3])):
        i = header.index(col)
        np.testing.assert_allclose([float(r[i]) for r in body], expect, rtol=1e-8, atol=1e-9)
    i = header.index("phase_name")
    assert body[0][i] == "LDS" and {r[i] for r in body} == {"LDS", "LSS", "RDS", "RSS"}
