"""Switching the control law mid-run (runner/switching.py): the schedule, the switcher's rules, the
metrics split by law, and an in-process run OPC -> resolved acceleration -> OPC over two gait cycles."""
import numpy as np
import pytest

from humanoid_gait import bringup, supervision
from humanoid_gait.bag.report import comparison_table
from humanoid_gait.config import ConfigError, load_config
from humanoid_gait.runner.metrics import metrics_by_law, run_summary
from humanoid_gait.runner.switching import (LawSwitcher, SwitchError, SwitchRequest, parse_schedule,
                                            parse_switch)
from humanoid_gait.sim import Simulation, main as sim_main

SCHEDULE = ["80:resolved_acceleration", "200:opc"]


class Law:
    def __init__(self, name, takes_phase=True):
        self.name, self.calls = name, []
        if not takes_phase:
            self.reset = lambda: self.calls.append(("reset",))

    def reset(self, phase):
        self.calls.append(("reset", phase))

    def command(self, phase, q, qd, ref, points):
        return np.full(12, float(len(self.name)))


def test_schedule_parses_ticks_and_specs_and_refuses_malformed_items():
    assert parse_switch("80:pkg.mod:Cls") == SwitchRequest(80, "pkg.mod:Cls")
    assert [r.tick for r in parse_schedule("200:opc,80:resolved_acceleration")] == [80, 200]
    for bad in ("opc", "-3:opc", "x:opc", "5:"):
        with pytest.raises(SwitchError, match="expected TICK:LAW"):
            parse_switch(bad)
    with pytest.raises(SwitchError, match="two switches at tick 7"):
        parse_schedule(["7:opc", "7:resolved_acceleration"])


def test_switcher_applies_a_switch_at_its_tick_after_reset_and_refuses_late_or_unknown_laws():
    a, b, c = Law("a"), Law("b"), Law("c", takes_phase=False)
    sw = LawSwitcher({"a": a, "b": b, "c": c}, "a", [SwitchRequest(2, "b")])
    assert sw.select(0, 0) is a and sw.select(1, 0) is a
    assert sw.select(2, 1) is b and b.calls == [("reset", 1)]
    sw.request(SwitchRequest(4, "c"))
    with pytest.raises(SwitchError, match="has been computed already"):
        sw.request(SwitchRequest(2, "a"))
    with pytest.raises(SwitchError, match="not among the laws built"):
        sw.request(SwitchRequest(9, "d"))
    sw.select(3, 1)
    assert sw.select(4, 2) is c and c.calls == [("reset",)] and sw.index == 2
    assert sw.switches() == ["0:a", "2:b", "4:c"]


def test_metrics_split_by_law_cover_each_laws_ticks():
    n = 10
    rows = {"t": np.arange(n) * 0.01, "tick": np.arange(n), "phase": np.ones(n, int),
            "points": np.zeros((n, 6, 3)), "torques": np.zeros((n, 12)),
            "law": np.array([0, 0, 0, 1, 1, 1, 1, 0, 0, 0])}
    rows["points"][:, 0, 0] = np.arange(n) * 0.1          # O1 x: 0.1 m per tick
    rows["torques"][3:7, 0] = 5.0
    by = metrics_by_law(rows, ("opc", "ra"))
    assert by["opc"]["ticks"] == 6 and by["ra"]["ticks"] == 4
    assert by["ra"]["distance_m"] == pytest.approx(0.4) and by["opc"]["distance_m"] == pytest.approx(0.3 + 0.2)
    assert by["ra"]["peak_torque_Nm"]["theta2"] == 5.0 and by["opc"]["peak_torque_Nm"]["theta2"] == 0.0
    assert "by_law" in run_summary(rows, laws=("opc", "ra"))
    assert "by_law" not in run_summary(dict(rows, law=np.zeros(n, int)), laws=("opc",))


def test_sim_refuses_a_bad_switch_before_it_starts(capsys):
    assert sim_main(["--cycles", "1", "--switch", "80:nonexistent_law"]) == 2
    assert "nonexistent_law" in capsys.readouterr().err


def test_in_process_run_walks_through_opc_resolved_acceleration_opc():
    """Four gait cycles: the walk goes on after both switches (each law's stretch moves forward)."""
    rec = Simulation(load_config(), switch=SCHEDULE).run(cycles=4)
    assert rec.status == "ok" and rec.cycles == 4, rec.message
    assert rec.laws == ("opc", "resolved_acceleration")
    law = rec["law"]
    assert (law[:80] == 0).all() and (law[80:200] == 1).all() and (law[200:] == 0).all()
    assert len(law) > 400
    by_law = run_summary(rec.rows, laws=rec.laws)["by_law"]
    assert by_law["resolved_acceleration"]["ticks"] == 120
    assert by_law["opc"]["distance_m"] > 0 and by_law["resolved_acceleration"]["distance_m"] > 0


@pytest.mark.parametrize("args,message", [
    (["--switch", "80:no_such_law"], "switch 80:no_such_law: unknown controller 'no_such_law'"),
    (["switch_laws:=other_law"], "switch_laws 'other_law': unknown controller 'other_law'"),
    (["simulation.switch:=90:third_law"], "switch 90:third_law: unknown controller 'third_law'"),
    (["--switch", "eighty:opc"], "switch 'eighty:opc': expected TICK:LAW"),
    (["--ros-args", "-r", "__ns:=robot1"], "the namespace must be absolute"),
    (["--ros-args", "-r", "joint_states"], "remap 'joint_states': expected from:=to"),
    (["--ros-args", "-r", "__node:=other"], "only __ns and topic remaps apply to the whole graph"),
])
def test_bringup_refuses_a_bad_switch_or_remap_before_anything_starts(tmp_path, capsys, args, message):
    code = bringup.main(["--bag-dir", str(tmp_path / "bags"), "--run-name", "bad", "--domain-id", "230",
                         "--quiet", *args])
    out = capsys.readouterr()
    assert code == 2 and message in out.err, out.err
    assert not (tmp_path / "bags").exists()


def test_one_domain_holds_one_run_per_namespace(tmp_path):
    """The run lock is (domain, namespace): a second run in the same domain and namespace is refused
    (here held by another process), one in another namespace is not."""
    import subprocess
    import sys
    holder = subprocess.Popen([sys.executable, "-c",
                               "import sys; from humanoid_gait import supervision as s; "
                               "s.claim_domain(229, 'holder', '/robot1'); print('held', flush=True); sys.stdin.read()"],
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    try:
        assert holder.stdout.readline().strip() == "held"
        with pytest.raises(ConfigError, match="namespace /robot1, is in use by holder"):
            supervision.claim_domain(229, "test", "/robot1")
        supervision.claim_domain(229, "test", "/robot2")
    finally:
        holder.stdin.close()
        holder.wait(timeout=60)


def test_compare_table_has_rows_per_law_when_a_run_switched():
    switched = {"by_law": {"opc": {"ticks": 188, "distance_m": 0.8, "speed_m_s": 0.4,
                                   "tracking_rms_m": {"O1.z": 1e-4}, "peak_torque_Nm": {"theta2": 90.0}},
                           "resolved_acceleration": {"ticks": 120, "distance_m": 0.5, "speed_m_s": 0.4}}}
    header, body = comparison_table(["a", "b"], [switched, {}])
    labels = {row[0]: row[2:] for row in body}
    assert labels["[opc] ticks"] == ["188", "-"]
    assert labels["[resolved_acceleration] distance"] == ["0.5", "-"]
    assert labels["[opc] tracking RMS O1.z"] == ["0.1", "-"]
    assert not any(r[0].startswith("[") for r in comparison_table(["a"], [{}])[1])


def test_a_parameter_file_bringup_writes_for_a_namespaced_node_reads_back(tmp_path):
    """Bringup writes each node's section as /**/<node> (so it applies in any namespace); such a file
    is accepted again as a --params-file and read for that node."""
    from humanoid_gait.run_plan import read_parameter_file
    path = tmp_path / "p.yaml"
    path.write_text("/**/plant:\n  ros__parameters:\n    cycles: 3\n")
    supervision.check_parameter_files([path], ["plant", "opc_controller"])
    assert read_parameter_file(path, "plant") == {"cycles": 3}
    assert read_parameter_file(path, "opc_controller") == {}
