"""A normal run leaves node logs without a traceback or a FATAL line: bringup ends its children with
SIGINT once they have reported, and a node ends its spin between callbacks, never inside one."""
import pytest
from ros_support import run_bringup

pytestmark = pytest.mark.ros


def test_a_normal_run_logs_no_traceback_and_no_fatal(tmp_path):
    summary, output = run_bringup(tmp_path, "clean", "--cycles", "1")
    assert summary["ok"], output
    logs = sorted((tmp_path / "clean.logs").glob("*.log"))
    assert {p.stem for p in logs} >= {"plant", "recorder", "computed_torque", "opc_controller"}
    for log in logs:
        text = log.read_text()
        assert "Traceback" not in text and "FATAL" not in text, f"{log.name}:\n{text[-2000:]}"
    assert "Traceback" not in output
    # every node ended cleanly after its report (a crash at shutdown must not hide behind "ok")
    assert set(summary["exit_codes"].values()) == {0}, summary["exit_codes"]
    assert summary["lost_messages"] == 0 and summary["observer_faults"] == {}
    assert "node exits:" not in output
