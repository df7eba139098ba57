"""`humanoid-gait analyze` / `compare` work from the bag alone: the per-tick arrays read from a bag equal
the in-process run's, the metrics equal values computed here straight from the raw messages, the
figures are written, the model parameters come from the bag's metadata (defaults, with a warning,
when a bag has none), and two runs (OPC vs resolved acceleration) compare side by side."""
from __future__ import annotations

import json
import warnings

import numpy as np
import pytest

from ros_support import run_bringup

from humanoid_gait.bag.reader import array_payload, read_messages

pytestmark = pytest.mark.ros

PNG = b"\x89PNG\r\n\x1a\n"
ROW_KEYS = ("t", "phase", "q", "qd", "qdd", "u", "torques", "reactions", "ground", "points",
            "point_velocities", "ref_p", "ref_v", "ref_dt", "loop_error", "contact")


def stamp_s(header) -> float:
    return header.stamp.sec + header.stamp.nanosec * 1e-9


@pytest.fixture(scope="module")
def opc_analysis(opc_bag, tmp_path_factory):
    from humanoid_gait.bag.report import analyze
    _, bag = opc_bag
    out = tmp_path_factory.mktemp("opc-analysis")
    paths = analyze(bag, out, quiet=True)
    return paths, out


def test_rows_from_the_bag_equal_the_in_process_run(opc_bag):
    from humanoid_gait.bag.rows import read_run
    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation
    _, bag = opc_bag
    run = read_run(bag)
    rec = Simulation(load_config()).run(cycles=2)
    assert run.notes == [] and run.config_from_bag and run.controller == "opc"
    assert run.stop_reason == "2 gait cycles" and run.last_run_complete
    assert run.n_ticks == rec.n_ticks
    assert tuple(run.reaction_labels) == tuple(rec.reaction_labels)
    for key in ROW_KEYS:
        ours, theirs = np.asarray(run.rows[key], float), np.asarray(rec.rows[key], float)
        assert ours.shape == theirs.shape, key
        np.testing.assert_array_equal(np.isnan(ours), np.isnan(theirs), err_msg=key)
        assert np.nanmax(np.abs(ours - theirs)) <= 1e-9, key
    # the double-support reference carries 7 labels (O1 xyz, G1 xyz, heel.z): heel x, y are NaN there
    ds = np.isin(run.rows["phase"], (0, 2))
    assert np.isnan(run.rows["ref_p"][ds][:, 3:5]).all() and np.isfinite(run.rows["ref_p"][ds][:, 5]).all()


@pytest.mark.slow
def test_metrics_equal_values_computed_from_the_raw_bag(opc_bag, opc_analysis):
    _, bag = opc_bag
    paths, out = opc_analysis
    metrics = json.loads((out / "metrics.json").read_text())
    msgs = read_messages(bag, ["/joint_states", "/plant/applied_effort", "/plant/key_points", "/gait/phase",
                               "/plant/ground_wrench/left", "/plant/ground_wrench/right"])
    joints = {stamp_s(m.header): np.asarray(m.velocity) for _, m in msgs["/joint_states"]}
    effort = {stamp_s(m.header): np.asarray(m.effort) for _, m in msgs["/plant/applied_effort"]}
    t = np.array(sorted(joints))
    assert metrics["ticks"] == len(t) == len(effort)
    qd = np.array([joints[s] for s in t])
    T = np.array([effort[s] for s in t])
    power = T * qd
    work = np.sum((np.abs(power[1:]) + np.abs(power[:-1])) * np.diff(t)[:, None]) / 2     # trapezoid of sum|T qd|
    positive = np.sum((np.maximum(power[1:], 0) + np.maximum(power[:-1], 0)) * np.diff(t)[:, None]) / 2
    assert metrics["work"]["mechanical_work_J"] == pytest.approx(work, rel=1e-9)
    assert metrics["work"]["positive_work_J"] == pytest.approx(positive, rel=1e-9)
    o1_x = [array_payload(m)[2][0, 0, 0] for _, m in msgs["/plant/key_points"]]
    assert metrics["distance_m"] == pytest.approx(o1_x[-1] - o1_x[0], abs=1e-12)
    mass, g = 56.0, 9.81                          # config/walker.yaml, which the run used
    assert metrics["mass_kg"] == mass
    assert metrics["work"]["cost_of_transport"] == pytest.approx(positive / (mass * g * (o1_x[-1] - o1_x[0])), rel=1e-9)
    from humanoid_gait.model.names import JOINT_NAMES
    for j, name in enumerate(JOINT_NAMES):
        assert metrics["torque_Nm"][name]["peak"] == pytest.approx(np.max(np.abs(T[:, j])), abs=1e-12)
    for side in ("left", "right"):
        fz = max(m.wrench.force.z for _, m in msgs[f"/plant/ground_wrench/{side}"])
        assert metrics["ground_peak_fz_N"][side] == pytest.approx(fz, abs=1e-12)
    phases = [int(array_payload(m)[2].reshape(-1)[0]) for _, m in msgs["/gait/phase"]][:len(t)]
    ds_entries = sum(1 for k, p in enumerate(phases) if p in (0, 2) and (k == 0 or phases[k - 1] != p))
    assert metrics["steps"]["heel_strikes"] == ds_entries - 1
    assert metrics["controller"] == "opc" and metrics["config_from_bag"] is True
    csv_rows = (out / "metrics.csv").read_text().splitlines()
    assert csv_rows[0] == "metric,value"
    assert any(r.startswith("work.mechanical_work_J,") for r in csv_rows)
    ticks_csv = (out / "ticks.csv").read_text().splitlines()
    assert len(ticks_csv) == len(t) + 1 and "torques.theta2" in ticks_csv[0]


def test_bringup_summary_reports_what_analyze_and_sim_report(opc_bag, opc_analysis):
    """One definition of each summary metric (humanoid_gait.runner.metrics): bringup's summary of the
    bag, `analyze` of the bag and the in-process run's summary agree."""
    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation, summarize
    summary, _ = opc_bag
    paths, _ = opc_analysis
    metrics = paths["metrics"]
    a = summary["analysis"]
    sim = summarize(Simulation(load_config()).run(cycles=2))
    assert a["phases"] == sim["phases"]
    for key in ("distance_m", "duration_s", "speed_m_s"):
        assert a[key] == metrics[key] and a[key] == pytest.approx(sim[key], abs=1e-9), key
    for lab, rms in a["tracking_rms_m"].items():
        assert rms == metrics["tracking_m"]["all"][lab]["rms"], lab
        assert rms == pytest.approx(sim["tracking_rms_m"][lab], rel=1e-6, abs=1e-12), lab
    assert set(a["tracking_rms_m"]) == set(sim["tracking_rms_m"])
    for name, peak in a["peak_torque_Nm"].items():
        assert peak == metrics["torque_Nm"][name]["peak"] == pytest.approx(sim["peak_torque_Nm"][name], abs=1e-9)


def test_thesis_figures_are_written(opc_analysis):
    paths, out = opc_analysis
    figures = sorted(p.name for p in out.glob("*.png"))
    expected = [f"fig5_{n:02d}" for n in range(1, 19)] + ["fig_contact"]
    assert [name for name in expected if not any(f.startswith(name) for f in figures)] == []
    for name in figures:
        data = (out / name).read_bytes()
        assert data.startswith(PNG) and len(data) > 5_000, name


@pytest.fixture(scope="module")
def heavy_bag(tmp_path_factory):
    """A short run of a heavier walker: the analysis must take the mass from the bag."""
    out = tmp_path_factory.mktemp("heavy")
    summary, output = run_bringup(out, "heavy", "--composed", "--max-ticks", "30", "--no-viz", "walker.mass:=70.0")
    assert summary["ok"], output
    return summary["bag"]


@pytest.mark.slow
def test_model_parameters_come_from_the_bag(heavy_bag, tmp_path, capsys):
    from humanoid_gait.cli import main
    assert main(["analyze", str(heavy_bag), "--out", str(tmp_path / "a"), "--gif", "--quiet"]) == 0
    metrics = json.loads((tmp_path / "a" / "metrics.json").read_text())
    assert metrics["mass_kg"] == pytest.approx(70.0) and metrics["ticks"] == 30
    assert metrics["stop_reason"] == "30 ticks"
    gif = (tmp_path / "a" / "gait.gif").read_bytes()
    assert gif[:6] in (b"GIF89a", b"GIF87a") and len(gif) > 1_000
    assert "30 ticks" in capsys.readouterr().out


def test_a_bag_without_config_falls_back_to_defaults_with_a_warning(heavy_bag, tmp_path):
    from mcap.reader import make_reader
    from mcap.writer import Writer
    from humanoid_gait.bag.rows import BagConfigWarning, read_run
    bare = tmp_path / "bare.mcap"
    with open(heavy_bag, "rb") as src, open(bare, "wb") as dst:
        reader = make_reader(src)
        writer = Writer(dst)
        writer.start(profile="ros2", library="test")
        schemas, channels = {}, {}
        for schema, channel, message in reader.iter_messages():
            if schema.id not in schemas:
                schemas[schema.id] = writer.register_schema(schema.name, schema.encoding, schema.data)
            if channel.id not in channels:
                channels[channel.id] = writer.register_channel(channel.topic, channel.message_encoding,
                                                               schemas[schema.id], channel.metadata)
            writer.add_message(channels[channel.id], message.log_time, message.data, message.publish_time)
        writer.finish()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        run = read_run(bare)
    assert any(issubclass(w.category, BagConfigWarning) for w in caught)
    assert not run.config_from_bag and run.n_ticks == 30
    assert run.model.params.total_mass == pytest.approx(56.0)     # config/walker.yaml's default


def test_compare_opc_with_resolved_acceleration(opc_bag, ra_bag, tmp_path, capsys):
    from humanoid_gait.cli import main
    _, a = opc_bag
    _, b = ra_bag
    assert main(["compare", str(a), str(b), "--out", str(tmp_path), "--quiet"]) == 0
    printed = capsys.readouterr().out
    assert "opc" in printed and "resolved_acceleration" in printed and "mechanical work" in printed
    table = json.loads((tmp_path / "compare.json").read_text())
    assert table["header"][2:] == ["opc (opc)", "ra (resolved_acceleration)"]
    rows = {r[0]: r for r in table["table"]}
    ma, mb = table["metrics"]
    assert float(rows["mechanical work sum|T qd|"][2]) == pytest.approx(ma["work"]["mechanical_work_J"], rel=1e-3)
    assert float(rows["mechanical work sum|T qd|"][3]) == pytest.approx(mb["work"]["mechanical_work_J"], rel=1e-3)
    assert ma["work"]["mechanical_work_J"] != mb["work"]["mechanical_work_J"]
    md = (tmp_path / "compare.md").read_text().splitlines()
    work = next(line for line in md if line.startswith("| mechanical work"))
    assert work.replace("\\|", "").count("|") == md[2].count("|")      # as many cells as the header's
    assert ma["ticks"] == mb["ticks"] or abs(ma["ticks"] - mb["ticks"]) < 40          # both walk two cycles
    md = (tmp_path / "compare.md").read_text()
    assert md.count("|") > 40 and "tracking RMS O1.x" in md
    for name in ("compare_tracking", "compare_torques", "compare_ground_forces"):
        data = (tmp_path / f"{name}.png").read_bytes()
        assert data.startswith(PNG) and len(data) > 10_000, name
