"""Configuration is validated before anything moves: one message naming key, value and what
was expected."""
from pathlib import Path

import pytest

from humanoid_gait.config import ConfigError, load_config, parse_override
from humanoid_gait.errors import StartPostureError
from humanoid_gait.sim import Simulation


def test_defaults_load_and_are_the_thesis_values():
    cfg = load_config()
    assert cfg["walker"]["mass"] == 56.0 and cfg["walker"]["height"] == 1.60
    assert cfg["simulation"]["dt"] == 0.01 and cfg["simulation"]["integrator"] == "euler"
    assert cfg["gait"]["reference"] == "preview" and cfg["opc"]["dt_ss"] == 0.06
    thesis = load_config(Path(__file__).resolve().parents[1] / "config" / "thesis.yaml")
    assert thesis["gait"]["reference"] == "thesis" and thesis["gait"]["heel_strike"] == "reinit"
    assert thesis["opc"]["dt_ss"] == 0.02 and thesis["opc"]["dt_ds"] == 0.05
    assert cfg["phase_selector"] == {"heel_contact_height": 0.001, "heel_o1_distance": 0.02}


@pytest.mark.parametrize("key,value,fragment", [
    ("walker.mas", 60.0, "walker.mas = 60.0: unknown parameter (did you mean walker.mass?)"),
    ("walker.mass", -3.0, "walker.mass = -3.0: expected a value > 0"),
    ("walker.mass", "heavy", "walker.mass = 'heavy': expected a number"),
    ("walker.height", float("nan"), "expected a finite number"),
    ("opc.dt_ss", 0.0, "opc.dt_ss = 0.0: expected a value > 0"),
    ("opc.h_ss", [1.0, 2.0], "opc.h_ss = [1.0, 2.0]: expected a list of 9 numbers"),
    ("opc.r_ds", [0.1, 0.1, -0.1, 0.1, 0.1, 0.1], "expected weights >= 0"),
    ("computed_torque.weights", [1.0] * 11 + [0.0], "expected weights > 0"),
    ("simulation.integrator", "rk45", "expected one of euler, rk4"),
    ("simulation.substeps", 0, "expected a whole number in [1, 1000]"),
    ("simulation.substeps", 2.5, "expected a whole number"),
    ("phase_selector.heel_contact_height", -0.001, "expected a value > 0"),
    ("gait.start_phase", "LSS", "expected one of LDS, RDS"),
    ("walker.mass_fraction.hat", 1.5, "expected a fraction in (0, 1)"),
])
def test_bad_values_are_named(key, value, fragment):
    with pytest.raises(ConfigError) as err:
        load_config(None, {key: value})
    assert fragment in str(err.value)


def test_parameter_files_are_checked(tmp_path):
    good = tmp_path / "good.yaml"
    good.write_text("/**:\n  ros__parameters:\n    walker:\n      mass: 70.0\n")
    assert load_config(good)["walker"]["mass"] == 70.0
    bad = tmp_path / "bad.yaml"
    bad.write_text("/**:\n  ros__parameters:\n    walker:\n      masss: 70.0\n")
    with pytest.raises(ConfigError, match="walker.masss = 70.0: unknown parameter"):
        load_config(bad)
    broken = tmp_path / "broken.yaml"
    broken.write_text("walker: [1, 2\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(broken)
    with pytest.raises(ConfigError, match="does not exist"):
        load_config(tmp_path / "missing.yaml")


def test_command_line_overrides():
    assert parse_override("walker.mass:=60") == ("walker.mass", 60)
    assert parse_override("opc.s_ss:=[1e-4, 2e-4]") == ("opc.s_ss", [1e-4, 2e-4])
    assert parse_override("simulation.integrator=rk4") == ("simulation.integrator", "rk4")
    with pytest.raises(ConfigError, match="expected key:=value"):
        parse_override("walker.mass")


def test_an_unreachable_starting_posture_is_reported():
    cfg = load_config(None, {"gait.o1_height": 1.0})
    with pytest.raises(StartPostureError, match="starting posture .* is unreachable: .* cannot reach"):
        Simulation(cfg)
