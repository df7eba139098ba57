"""A configuration mistake stops bringup before anything starts: exit code 2, one message naming the key,
the value and what was expected, no child process, no bag. The in-process cases call bringup.main (it
returns before any process or ROS participant exists); two cases run bringup as a process."""
from __future__ import annotations

import subprocess
import sys

import pytest

from ros_support import REPO, private_domain_id, ros_env

from humanoid_gait import bringup


def run_main(tmp_path, capsys, *args):
    code = bringup.main(["--bag-dir", str(tmp_path / "bags"), "--run-name", "bad", "--domain-id", "230",
                         "--quiet", *args])
    out = capsys.readouterr()
    return code, out.out + out.err


@pytest.mark.parametrize("args,message", [
    (["walker.mas:=60.0"], "walker.mas = 60.0: unknown parameter (did you mean walker.mass?)"),
    (["walker.mass:=-3.0"], "walker.mass = -3.0: expected a value > 0"),
    (["--ros-args", "-p", "opc.dt_ss:=0.0"], "opc.dt_ss = 0.0: expected a value > 0"),
    (["simulation.integrator:=rk45"], "simulation.integrator = 'rk45': expected one of euler, rk4"),
    (["cycles:=2.5"], "cycles = 2.5: expected a whole number"),
    (["--cycles", "-1"], "cycles = -1: expected a whole number >= 0"),
    (["tick_timeout:=0"], "tick_timeout = 0: expected a number > 0"),
    (["drain_timeout:=soon"], "drain_timeout = 'soon': expected a number"),
    (["real_time:=maybe"], "real_time = 'maybe': expected true or false"),
    (["tick_timout:=3"], "tick_timout = 3: unknown parameter (did you mean tick_timeout?)"),
    (["tick_period:=0.02"], "tick_period = 0.02: unknown parameter"),      # the tick is simulation.dt
    (["walker_config:=/no/such.yaml"], "walker_config = '/no/such.yaml': expected an existing parameter file"),
    (["--walker-config", "/no/such.yaml"], "--walker-config /no/such.yaml: the file does not exist"),
    (["--params-file", "/no/such.yaml"], "parameter file /no/such.yaml: does not exist"),
    (["mass60"], "command-line parameter 'mass60': expected key:=value"),
    (["controller:=no_such_law"], "unknown controller 'no_such_law'"),
    (["--rt-priority", "20"], "--rt-priority 20: applies with the real-time tuning only (--real-time or --rt-tuning)"),
    (["--real-time", "--no-rt-tuning", "--rt-priority", "5"], "--rt-priority 5: applies with the real-time tuning only"),
    (["--real-time", "--rt-priority", "100"], "--rt-priority 100: expected 0 (normal scheduling) or a SCHED_FIFO"),
    (["--no-low-latency"], "--no-low-latency: applies with the real-time tuning only (--real-time or --rt-tuning)"),
    (["nice:=-5"], "nice = -5: expected a whole number >= 0"),
])
def test_a_bad_parameter_stops_the_run_before_anything_starts(tmp_path, capsys, args, message):
    code, output = run_main(tmp_path, capsys, *args)
    assert code == 2, output
    assert message in output
    assert len([line for line in output.splitlines() if line.strip()]) == 1, output   # one message
    assert not (tmp_path / "bags").exists()                  # no bag, no logs, no summary


@pytest.mark.parametrize("text,message", [
    ("plant:\n  ros__parameters:\n    cycles: -2\n", "cycles = -2: expected a whole number >= 0"),
    ("plnat:\n  ros__parameters:\n    cycles: 1\n", "section 'plnat' is no node of the graph"),
    ("plant:\n  cycles: 1\n", "section 'plant': expected 'ros__parameters: {key: value, ...}'"),
    ("/**:\n  ros__parameters:\n    walker:\n      mas: 60.0\n", "walker.mas = 60.0: unknown parameter"),
    ("/**:\n  ros__parameters:\n    status_evry: 5\n", "status_evry = 5: unknown parameter (did you mean status_every?)"),
    ("plant: [1, 2\n", "not valid YAML"),
    ("just text\n", "expected sections '<node>: ros__parameters: {...}', got a str"),
])
def test_parameter_files_are_checked(tmp_path, capsys, text, message):
    params = tmp_path / "params.yaml"
    params.write_text(text)
    code, output = run_main(tmp_path, capsys, "--params-file", str(params))
    assert code == 2 and message in output, output
    assert not (tmp_path / "bags").exists()


def test_an_unreachable_starting_posture_is_reported(tmp_path, capsys):
    code, output = run_main(tmp_path, capsys, "gait.o1_height:=1.0")
    assert code == 2
    assert "starting posture (LDS, O1 at 1.000 m" in output and "is unreachable" in output
    assert not (tmp_path / "bags").exists()


@pytest.mark.parametrize("args,message", [
    (["walker.mass:=-3.0"], "bringup: configuration error: walker.mass = -3.0: expected a value > 0"),
    (["gait.o1_height:=1.0"], "is unreachable"),
])
def test_bringup_as_a_process_exits_2_and_starts_nothing(tmp_path, args, message):
    domain = private_domain_id()
    proc = subprocess.run([sys.executable, "-m", "humanoid_gait.bringup", "--bag-dir", str(tmp_path / "bags"),
                           "--run-name", "bad", "--domain-id", str(domain), *args],
                          cwd=REPO, env=ros_env(domain), capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2, proc.stdout + proc.stderr
    assert message in proc.stderr and "started" not in proc.stdout, proc.stdout + proc.stderr
    assert not (tmp_path / "bags").exists()
