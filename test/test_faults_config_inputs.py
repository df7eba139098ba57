"""Bad configurations, tried as a careless user or an attacker would: every one stops bringup (or the
in-process runner) before anything starts, with exit code 2 and one line naming the option, key or file.
In-process through bringup.main, which returns before any process or ROS participant exists."""
from __future__ import annotations

import json
import time
import tracemalloc
from types import SimpleNamespace

import pytest

from ros_support import end_process, private_domain_id, start_bringup

from humanoid_gait import bringup, sim, supervision
from humanoid_gait.config import (ConfigError, YAML_MAX_NODES, check_tested_body, load_config, parse_override,
                                  parse_yaml, untested_body)
from humanoid_gait.run_plan import RunPlan, parse_args
from humanoid_gait.run_summary import walk_shortfall
from humanoid_gait.supervision import check_domain_id, valid_domain_ids, validate_plan


def alias_bomb(levels: int = 10, width: int = 9) -> str:
    """A flow sequence of `levels` anchors, each `width` aliases of the one before: width**levels nodes."""
    items = [f"&a0 [{', '.join(['lol'] * width)}]"]
    items += [f"&a{i} [{', '.join([f'*a{i - 1}'] * width)}]" for i in range(1, levels)]
    return "[" + ", ".join(items) + "]"


BOMB = alias_bomb()


@pytest.fixture(autouse=True)
def linux_default_ephemeral_ports(monkeypatch):
    """The domain-id cases as on a host with Linux's default ephemeral ports, whatever this host has."""
    monkeypatch.setattr(supervision, "ephemeral_ports", lambda: supervision.DEFAULT_EPHEMERAL)


def cases(rows, prefix: str = ""):
    """pytest params of (attack, *rest) rows, each marked fault(group="configuration", attack=...)."""
    return [pytest.param(*rest, id=prefix + attack,
                         marks=pytest.mark.fault(group="configuration", attack=prefix + attack))
            for attack, *rest in rows]


def run_main(tmp_path, capsys, *args, domain: bool = True):
    base = ["--bag-dir", str(tmp_path / "bags"), "--run-name", "bad", "--quiet"]
    if domain:
        base += ["--domain-id", str(private_domain_id())]
    code = bringup.main(base + list(args))
    out = capsys.readouterr()
    return code, out.out + out.err


def assert_refused(tmp_path, code, output, *fragments):
    lines = [line for line in output.splitlines() if line.strip()]
    assert code == 2, output
    assert len(lines) == 1 and lines[0].startswith("bringup: "), output          # one line
    for fragment in fragments:
        assert fragment in lines[0], output
    assert not (tmp_path / "bags").exists()                                   # no bag, no logs


OPTIONS = [
    ("domain -1", ["--domain-id", "-1"], ["argument --domain-id: -1: a ROS domain id is a whole number >= 0"]),
    ("domain 233", ["--domain-id", "233"], ["argument --domain-id: 233: its ports would end at", "beyond 65535"]),
    ("domain 300", ["--domain-id", "300"], ["argument --domain-id: 300:"]),
    ("domain in the ephemeral ports", ["--domain-id", "150"],
     ["argument --domain-id: 150: its ports 44900-44973 collide with this host's ephemeral ports"]),
    ("domain not a number", ["--domain-id", "seven"], ["argument --domain-id: expected a ROS domain id, got 'seven'"]),
    ("startup timeout 0", ["--startup-timeout", "0"], ["argument --startup-timeout: expected a number of seconds > 0"]),
    ("startup timeout nan", ["--startup-timeout", "nan"], ["argument --startup-timeout:", "got 'nan'"]),
    ("startup timeout inf", ["--startup-timeout", "inf"], ["argument --startup-timeout:", "got 'inf'"]),
    ("startup timeout negative", ["--startup-timeout", "-5"], ["argument --startup-timeout:", "got '-5'"]),
    ("live port", ["--live-port", "70000"], ["argument --live-port: expected a whole number in 0..65535"]),
    ("seconds nan", ["--seconds", "nan"], ["seconds = nan: expected a finite number"]),
    ("seconds negative", ["--seconds", "-1"], ["seconds = -1.0: expected a number >= 0"]),
    ("max ticks negative", ["--max-ticks", "-3"], ["max_ticks = -3: expected a whole number >= 0"]),
    ("cycles not a number", ["--cycles", "two"], ["argument --cycles: invalid int value: 'two'"]),
]
OVERRIDES = [
    ("alias bomb in a value", [f"walker.mass:={BOMB}"],
     ["command-line parameter walker.mass:=: refused: its aliases expand to more than"]),
    ("recursive alias", ["walker.mass:=&a [1, *a]"], ["walker.mass:=: refused: an alias refers to the node"]),
    ("nesting 100 deep", ["walker.mass:=" + "[" * 100 + "]" * 100],
     ["walker.mass:=: refused: nested deeper than 64 levels"]),
    ("broken YAML", ["walker.mass:=[1, 2"], ["command-line parameter walker.mass:=: not valid YAML"]),
    ("exponent parses: mass 1.0e6", ["walker.mass:=1.0e6"], ["walker.mass = 1e+06: outside the tested range 45-90 kg"]),
    ("mass 30 kg", ["walker.mass:=30"], ["walker.mass = 30: outside the tested range 45-90 kg", "--allow-untested"]),
    ("mass 200 kg", ["walker.mass:=200.0"], ["walker.mass = 200: outside the tested range"]),
    ("height 0.5 m", ["walker.height:=0.5"], ["walker.height = 0.5: outside the tested range 1.45-1.9 m"]),
    ("height 2.3 m", ["walker.height:=2.3"], ["walker.height = 2.3: outside the tested range"]),
    ("height 1.0e+3", ["walker.height:=1.0e+3"], ["walker.height = 1000: outside the tested range"]),
    ("gravity 0", ["walker.gravity:=0"], ["walker.gravity = 0: the gait needs gravity > 0"]),
    ("gravity negative", ["walker.gravity:=-9.81"], ["walker.gravity = -9.81: expected a value >= 0"]),
    ("mass nan", ["walker.mass:=.nan"], ["walker.mass = nan: expected a finite number"]),
    ("mass inf", ["walker.mass:=.inf"], ["walker.mass = inf: expected a finite number"]),
    ("mass empty", ["walker.mass:="], ["walker.mass = '': expected a number"]),
    ("mass a mapping", ["walker.mass:={a: 1}"], ["walker.mass = {'a': 1}: expected a number"]),
    ("mass a list of 5000", ["walker.mass:=[" + ", ".join(["0"] * 5000) + "]"],
     ["walker.mass = <a list of 5000 items>: expected a number"]),
    ("a list of 20000", ["walker.mass:=[" + ", ".join(["0"] * 20000) + "]"],
     ["walker.mass:=: refused: more than 10000 nodes, no parameter file is that large"]),
    ("mass a boolean", ["walker.mass:=true"], ["walker.mass = True: expected a number"]),
    ("list too short", ["opc.s_ss:=[1.0e-4]"], ["opc.s_ss = [0.0001]: expected a list of 10 numbers"]),
    ("dt negative", ["simulation.dt:=-1e-2"], ["simulation.dt = -0.01: expected a value > 0"]),
    ("substeps 0", ["simulation.substeps:=0"], ["simulation.substeps = 0: expected a whole number in [1, 1000]"]),
    ("substeps 1.5", ["simulation.substeps:=1.5"], ["simulation.substeps = 1.5: expected a whole number"]),
    ("start phase", ["gait.start_phase:=LSS"], ["gait.start_phase = 'LSS': expected one of LDS, RDS"]),
    ("contact check", ["contact.check:=sometimes"], ["contact.check = 'sometimes': expected one of off, report, fail"]),
    ("status every 0", ["status_every:=0"], ["status_every = 0: expected a whole number >= 1"]),
    ("drain timeout nan", ["drain_timeout:=.nan"], ["drain_timeout = nan: expected a finite number"]),
    ("cycles inf", ["cycles:=.inf"], ["cycles = inf: expected a finite number"]),
    ("tick timeout negative", ["tick_timeout:=-1"], ["tick_timeout = -1: expected a number > 0"]),
    ("unknown core key", ["walker.masss:=60.0"], ["walker.masss = 60.0: unknown parameter (did you mean walker.mass?)"]),
]


@pytest.mark.parametrize("args,fragments", cases(OPTIONS + OVERRIDES))
def test_a_bad_option_or_value_is_refused_in_one_line(tmp_path, capsys, args, fragments):
    code, output = run_main(tmp_path, capsys, *args, domain=not args[0].startswith("--domain-id"))
    assert_refused(tmp_path, code, output, *fragments)


BINARY = bytes(range(256)) * 4
UTF16 = "/**:\n  ros__parameters:\n    walker:\n      mass: 60.0\n".encode("utf-16")
FILES = [
    ("empty file", b"", ["empty (no parameters)"]),
    ("only comments", b"# nothing\n\n   # here\n", ["empty (no parameters)"]),
    ("no ros__parameters", b"/**:\n  walker:\n    mass: 60.0\n",
     {"--walker-config": ["section '/**' has no ros__parameters"],
      "--params-file": ["section '/**': expected 'ros__parameters: {key: value, ...}', got {'walker': {'mass': 60.0}}"]}),
    ("ros__parameters not a mapping", b"/**:\n  ros__parameters: 5\n",
     {"--walker-config": ["section '/**': ros__parameters is no mapping"],
      "--params-file": ["section '/**': expected 'ros__parameters: {key: value, ...}', got {'ros__parameters': 5}"]}),
    ("a list at the top", b"- 1\n- 2\n", ["expected sections '<node>: ros__parameters: {...}'", "got a list"]),
    ("binary", BINARY, ["not UTF-8 text (byte 0x80 at offset 128"]),
    ("UTF-16", UTF16, ["UTF-16 text; expected UTF-8"]),
    ("NUL bytes", b"/**:\n  ros__parameters:\n\x00\x00\n", ["holds NUL bytes"]),
    ("alias bomb file", f"/**:\n  ros__parameters:\n    walker:\n      mass: {BOMB}\n".encode(),
     ["refused: its aliases expand to more than"]),
    ("broken YAML file", b"/**:\n  ros__parameters: [1, 2\n", ["not valid YAML"]),
    ("2 MB file", b"# " + b"x" * (2 << 20) + b"\n", ["larger than 262144 bytes"]),
    ("untested body in a file", b"/**:\n  ros__parameters:\n    walker:\n      mass: 30.0\n",
     ["walker.mass = 30: outside the tested range 45-90 kg"]),
    ("exponent in a file parses", b"/**:\n  ros__parameters:\n    walker:\n      height: 1e3\n",
     ["walker.height = 1000: outside the tested range"]),
]


@pytest.mark.parametrize("option,content,fragments",
                         cases([(f"{option} {attack}", option, content, fragments)
                                for option in ("--walker-config", "--params-file")
                                for attack, content, fragments in FILES]))
def test_a_bad_config_file_is_refused_naming_it(tmp_path, capsys, option, content, fragments):
    path = tmp_path / "bad config.yaml"
    path.write_bytes(content)
    fragments = fragments[option] if isinstance(fragments, dict) else fragments
    code, output = run_main(tmp_path, capsys, option, str(path))
    names_key = fragments[0].startswith("walker.")           # a wrong value: the key is named, not the file
    assert_refused(tmp_path, code, output, *fragments, *([] if names_key else [str(path)]))


@pytest.mark.fault(group="configuration", attack="config file is a directory")
def test_a_directory_as_config_file_is_refused(tmp_path, capsys):
    (tmp_path / "conf").mkdir()
    code, output = run_main(tmp_path, capsys, "--walker-config", str(tmp_path / "conf"))
    assert_refused(tmp_path, code, output, f"--walker-config {tmp_path / 'conf'}: not a regular file")
    code, output = run_main(tmp_path, capsys, "--params-file", str(tmp_path / "conf"))
    assert_refused(tmp_path, code, output, f"parameter file {tmp_path / 'conf'}: not a regular file")


@pytest.mark.parametrize("value,fragment", cases([
    ("ROS_DOMAIN_ID=500", "500", "ROS_DOMAIN_ID = 500: its ports would end at"),
    ("ROS_DOMAIN_ID=120", "120", "ROS_DOMAIN_ID = 120: its ports"),
    ("ROS_DOMAIN_ID=abc", "abc", "ROS_DOMAIN_ID = 'abc': expected a whole number"),
]))
def test_a_bad_ros_domain_id_in_the_environment_is_refused(tmp_path, capsys, monkeypatch, value, fragment):
    monkeypatch.setenv("ROS_DOMAIN_ID", value)
    code, output = run_main(tmp_path, capsys, domain=False)
    assert_refused(tmp_path, code, output, fragment)


@pytest.mark.fault(group="configuration", attack="alias bomb: time and memory of the refusal")
def test_an_alias_bomb_is_refused_at_once_with_bounded_memory():
    """9**10 (3.5e9) nodes if expanded: refused while composing, before anything is built. Prints the figures."""
    tracemalloc.start()
    start = time.perf_counter()
    with pytest.raises(ConfigError, match=f"expand to more than {YAML_MAX_NODES} nodes"):
        parse_yaml(BOMB, "override walker.mass:=")
    elapsed = time.perf_counter() - start
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    print(f"alias bomb of {len(BOMB)} characters refused in {elapsed * 1e3:.1f} ms, peak {peak / 1e6:.2f} MB")
    assert peak < 20e6                      # what composing a few hundred nodes takes, not gigabytes
    # a document as large as the bound allows still loads
    assert len(parse_yaml("[" + ", ".join(["1.0e-3"] * (YAML_MAX_NODES - 1)) + "]", "test")) == YAML_MAX_NODES - 1


def test_exponents_parse_as_numbers():
    assert parse_yaml("[1.0e6, 1e-4, -2E+3, .5e1, 1.0e+6, 1_000.0, 7]", "test") == [1e6, 1e-4, -2e3, 5.0, 1e6, 1000.0, 7]
    assert parse_yaml("[1e, e5, 1.0.e5, '1e6']", "test") == ["1e", "e5", "1.0.e5", "1e6"]    # strings stay strings
    assert parse_override("walker.mass:=6.0e1") == ("walker.mass", 60.0)
    assert load_config(None, {"simulation.loop_tolerance": parse_yaml("1e-12", "x")})["simulation"]["loop_tolerance"] == 1e-12


def test_the_core_sweeps_untested_bodies_and_the_command_lines_refuse_them():
    """load_config (a parameter study in-process) takes 40-100 kg; check_tested_body is the command lines'."""
    for mass in (40.0, 100.0):
        cfg = load_config(None, {"walker.mass": mass})
        assert cfg["walker"]["mass"] == mass and untested_body(cfg)
        with pytest.raises(ConfigError, match=f"walker.mass = {mass:g}: outside the tested range 45-90 kg"):
            check_tested_body(cfg)
    for mass, height in ((45.0, 1.45), (90.0, 1.90), (56.0, 1.60)):
        check_tested_body(load_config(None, {"walker.mass": mass, "walker.height": height}))


def test_allow_untested_lets_the_body_through(tmp_path):
    argv = ["--bag-dir", str(tmp_path), "--run-name", "x", "--domain-id", "1", "walker.mass:=40.0"]
    args, overrides, files = parse_args(argv)
    with pytest.raises(ConfigError, match="walker.mass = 40: outside the tested range"):
        validate_plan(RunPlan(args, overrides, files))
    args, overrides, files = parse_args(["--allow-untested", *argv])
    validate_plan(RunPlan(args, overrides, files))           # no error: the run would start


@pytest.mark.parametrize("argv,fragment", cases([
    ("mass 30 kg", ["walker.mass:=30"], "walker.mass = 30: outside the tested range 45-90 kg (pass --allow-untested"),
    ("gravity 0", ["walker.gravity:=0"], "walker.gravity = 0: the gait needs gravity > 0"),
    ("alias bomb", ["walker.mass:=" + BOMB], "refused: its aliases expand to more than"),
], prefix="sim: "))
def test_the_in_process_runner_refuses_in_one_line(capsys, argv, fragment):
    assert sim.main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and fragment in err[0], err


@pytest.mark.fault(group="configuration", attack="sim --cycles 0")
def test_the_in_process_runner_refuses_zero_cycles(capsys):
    with pytest.raises(SystemExit) as exit_:
        sim.main(["--cycles", "0"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1 and "argument --cycles: expected a whole number >= 1" in err[0]


def test_usable_domain_ids_follow_the_port_mapping(monkeypatch):
    assert valid_domain_ids() == list(range(0, 102)) + list(range(215, 233))     # Linux's default ports
    assert all(check_domain_id(d) == d for d in (0, 101, 215, 232))
    monkeypatch.setattr(supervision, "ephemeral_ports", lambda: (49152, 65535))    # the IANA range
    assert valid_domain_ids() == list(range(0, 167))
    with pytest.raises(ConfigError, match="--domain-id 233: its ports would end at"):
        check_domain_id(233)


def plan_asking(**plant):
    return SimpleNamespace(parameters={"plant": plant})


@pytest.mark.parametrize("asked,plant,stop,failure", [
    ({"cycles": 2}, {"cycles": 2, "stop_reason": "2 gait cycles"}, "", ""),
    ({"cycles": 2}, {"cycles": 0, "stop_reason": "stalled: 2 gait cycles not completed within 10.0 s"}, "",
     "walked 0 of 2 gait cycles (stalled: 2 gait cycles not completed within 10.0 s)"),
    ({"cycles": 3}, {"cycles": 1, "stop_reason": "stalled: ..."}, "", "walked 1 of 3 gait cycles"),
    ({"cycles": 0, "seconds": 5.0}, {"cycles": 0, "t_end": 5.0, "stop_reason": "5.0 s"}, "", ""),
    ({"cycles": 0, "seconds": 5.0}, {"cycles": 0, "t_end": 2.0, "stop_reason": "?"}, "", "ran 2.00 of 5 s"),
    ({"cycles": 2, "max_ticks": 30}, {"cycles": 0, "ticks": 30, "stop_reason": "30 ticks"}, "", ""),
    ({"cycles": 0, "seconds": 600.0}, {"cycles": 0, "t_end": 3.0, "stop_reason": "SIGTERM"}, "SIGTERM", ""),
])
def test_a_run_that_walks_fewer_cycles_than_asked_is_no_success(asked, plant, stop, failure):
    found = walk_shortfall(plan_asking(**asked), plant, stop)
    assert (failure in found) if failure else found == "", found


@pytest.mark.ros
@pytest.mark.slow
@pytest.mark.fault(group="configuration", attack="a gait that never completes a cycle (stall): not ok")
def test_a_run_that_walks_no_cycle_fails_with_the_reason(tmp_path):
    """A double support of 50 s: the run stalls at the limit of 6 s of plant time without a gait cycle."""
    proc = start_bringup(tmp_path, "stall", "--composed", "--no-viz", "--no-bag", "--cycles", "1",
                         "--summary-json", str(tmp_path / "stall.json"), "gait.t_ds:=50.0")
    try:
        output, _ = proc.communicate(timeout=900)
    finally:
        end_process(proc)
    assert proc.returncode == 1, output
    assert "FAILED: walked 0 of 1 gait cycles (stalled: 1 gait cycles not completed within 6.0 s)" in output
    summary = json.loads((tmp_path / "stall.json").read_text())
    assert not summary["ok"] and summary["cycles"] == 0 and summary["ticks"] > 0


@pytest.mark.fault(group="configuration", attack="analysis: mass 30 kg")
def test_the_in_process_analysis_refuses_an_untested_body(tmp_path, capsys):
    from humanoid_gait.analysis.__main__ import main
    assert main(["walker.mass:=30", "--out", str(tmp_path / "figs")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "walker.mass = 30: outside the tested range 45-90 kg" in err[0], err
    assert not (tmp_path / "figs").exists()
