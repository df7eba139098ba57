"""contact.check in the ROS graph: a failing contact ends the run with exit 1, naming tick, foot and
condition, and the bag holds every tick up to it."""
import pytest
from ros_support import REPO, end_process, start_bringup

pytestmark = pytest.mark.ros


def test_contact_check_fail_stops_the_graph_with_a_complete_bag(tmp_path):
    from humanoid_gait.bag.rows import read_run
    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation
    thesis = REPO / "config" / "thesis.yaml"               # infeasible: the default holds every condition
    rec = Simulation(load_config(thesis)).run(cycles=2)    # report mode: where the first violation is
    tick, foot = next((k, f) for k in range(rec.n_ticks) for f in (0, 1) if rec["contact"][k, f, 6] > 0)
    proc = start_bringup(tmp_path, "fail", "--composed", "--no-viz", "--walker-config", str(thesis),
                         "contact.check:=fail")
    try:
        output, _ = proc.communicate(timeout=300)
    finally:
        end_process(proc)
    assert proc.returncode == 1, output
    side = ("left", "right")[foot]
    assert f"contact violation: tick {tick}, " in output and f"{side} foot contact violated" in output
    run = read_run(tmp_path / "fail.mcap")
    assert run.n_ticks == tick + 1 and "contact" in run.rows
    assert (run.rows["contact"][tick, foot, 6] > 0) and "Traceback" not in output
