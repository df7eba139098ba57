"""The command lines' common ground: exit codes (2 = usage or configuration, nothing started; 1 = the
run failed; 0 = ok), --version, help for every option, one default ROS domain for bringup and replay
(ROS_DOMAIN_ID, else 0; bringup's --domain-id auto picks a free one), and a run without a bag that
writes nothing into the bag directory."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from ros_support import REPO, private_domain_id, ros_env

from humanoid_gait import cli, replay, run_plan
from humanoid_gait.config import ConfigError
from humanoid_gait.version import package_version


def test_version(capsys):
    with pytest.raises(SystemExit) as done:
        cli.main(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"humanoid-gait {package_version()}"
    with pytest.raises(SystemExit) as done:
        run_plan.parse_args(["--version"])
    assert done.value.code == 0 and capsys.readouterr().out.strip() == f"humanoid-gait bringup {package_version()}"
    assert package_version().count(".") >= 1


@pytest.mark.parametrize("parser", [run_plan.build_parser, replay.build_parser], ids=["bringup", "replay"])
def test_every_option_has_help(parser):
    undocumented = [a.dest for a in parser()._actions if not a.help]
    assert undocumented == []


def test_the_default_run_name_is_what_the_help_says():
    args, overrides, files = run_plan.parse_args(["--no-bag"])
    plan = run_plan.RunPlan(args, overrides, files)
    help_text = next(a.help for a in run_plan.build_parser()._actions if a.dest == "run_name")
    assert "run-YYYYmmdd-HHMMSS-PID" in help_text
    stamp, pid = plan.run_name.rsplit("-", 1)
    assert pid.isdigit() and len(stamp) == len("run-20260101-120000")


@pytest.mark.parametrize("env,expected", [({}, 0), ({"ROS_DOMAIN_ID": "42"}, 42)])
def test_bringup_and_replay_default_to_the_ros_domain_of_the_environment(monkeypatch, env, expected):
    monkeypatch.delenv("ROS_DOMAIN_ID", raising=False)
    for key, value in env.items():
        monkeypatch.setenv(key, value)
    args, overrides, files = run_plan.parse_args(["--no-bag"])
    assert run_plan.RunPlan(args, overrides, files).domain_id == expected
    assert replay.default_domain_id() == expected


def test_domain_auto_picks_a_free_domain():
    args, overrides, files = run_plan.parse_args(["--no-bag", "--domain-id", "auto"])
    assert 1 <= run_plan.RunPlan(args, overrides, files).domain_id <= 101


@pytest.mark.parametrize("value", ["-1", "233", "many"])
def test_a_bad_domain_id_is_a_usage_error(value):
    with pytest.raises(ConfigError, match=f"argument --domain-id: .*{value}"):
        run_plan.parse_args(["--domain-id", value])


def test_a_run_without_a_bag_writes_nothing_into_the_bag_directory(tmp_path):
    domain = private_domain_id()
    bags = tmp_path / "bags"
    cmd = [sys.executable, "-m", "humanoid_gait.bringup", "--no-bag", "--bag-dir", str(bags), "--run-name", "nobag",
           "--domain-id", str(domain), "--no-viz", "--cycles", "0", "--max-ticks", "5"]
    out = subprocess.run(cmd, cwd=REPO, env=ros_env(domain), capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert "run nobag (processes): ok" in out.stdout and "5 ticks" in out.stdout    # the summary, printed
    assert not bags.exists()
    summary = tmp_path / "nobag.json"
    out = subprocess.run(cmd + ["--composed", "--summary-json", str(summary)], cwd=REPO, env=ros_env(domain),
                         capture_output=True, text=True, timeout=300)
    assert out.returncode == 0, out.stdout + out.stderr
    assert json.loads(summary.read_text())["ticks"] == 5 and not bags.exists()
