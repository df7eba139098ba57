"""Configuration: ROS 2 parameter files (``/**: ros__parameters: {...}``) with dotted overrides.

The default file `config/walker.yaml` defines every key; a user file or override may only set
keys that exist there, with a value of the same type (and list length), inside the ranges
below. Any mistake raises ConfigError naming the key, the value and what was expected, before
anything moves.
"""
from __future__ import annotations

import copy
import difflib
import math
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A parameter file or override is wrong; the message names key, value and expectation."""


def default_config_path() -> Path:
    here = Path(__file__).resolve().parent
    for cand in (here.parent / "config" / "walker.yaml",      # source tree / editable install
                 here / "config" / "walker.yaml"):
        if cand.exists():
            return cand
    try:                                                       # installed ament package
        # imported here: ament_index_python exists only in a ROS install, and only this fallback needs it
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("humanoid_gait")) / "config" / "walker.yaml"
    except Exception as exc:  # pragma: no cover - only without any config
        raise ConfigError("cannot find config/walker.yaml") from exc


POSITIVE = {
    "walker.mass", "walker.height", "walker.inertia_reference.mass",
    "walker.inertia_reference.height", "walker.hat_com_fraction",
    "gait.o1_height", "gait.reference_height", "gait.speed_ss", "gait.speed_ds", "gait.swing_height",
    "gait.swing_advance", "gait.stance_half_width", "gait.start_stride", "gait.heel_rise_time",
    "phase_selector.heel_contact_height", "phase_selector.heel_o1_distance",
    "opc.dt_ss", "opc.dt_ds", "simulation.dt", "simulation.loop_tolerance",
    "simulation.rank_tolerance", "simulation.max_joint_speed", "simulation.loop_failure",
    "contact.mu", "contact.foot_breadth",
    "gait.t_ss", "gait.t_ds", "gait.footstep_length", "gait.preview_time", "gait.preview_r",
    "computed_torque.contact_qp.max_load_rate", "computed_torque.contact_qp.normal_force_factor",
    "computed_torque.contact_qp.load_priority",
}
FRACTIONS = {"gait.ds_zmp_settle", "gait.swing_flat_by", "gait.swing_ramp"}      # in (0, 1]
NON_NEGATIVE = {"simulation.contract_tolerance", "resolved_acceleration.damping", "resolved_acceleration.kp_posture",
                "resolved_acceleration.kd_posture", "walker.gravity", "gait.step_length", "gait.touchdown_depth", "computed_torque.power_weight",
                "gait.heel_rise", "gait.start_speed", "contact.toe_length", "contact.min_normal_force", "gait.speed_blend_time", "opc.h_ds_heel", "opc.r_ds_heel",
                "gait.zmp_heel", "gait.zmp_toe", "gait.swing_zmp_gain",
                "computed_torque.contact_qp.load_weight", "computed_torque.contact_qp.load_weight_elastic",
                "computed_torque.contact_qp.cop_margin", "computed_torque.contact_qp.exit_load"}
NON_NEGATIVE_LISTS = {"opc.h_ss", "opc.r_ss", "opc.s_ss", "opc.h_ds", "opc.r_ds", "opc.s_ds",
                      "opc.s_ds_pivot", "opc.h_ss_zmp", "opc.r_ss_zmp", "opc.h_ds_zmp", "opc.r_ds_zmp"} | {f"resolved_acceleration.{k}_{p}" for k in ("kp", "kd", "w")
                                           for p in ("ss", "ds")}
POSITIVE_LISTS = {"computed_torque.weights", "computed_torque.contact_qp.slack_weight"}
CHOICES = {"simulation.integrator": ("euler", "rk4"), "opc.ds_mode": ("constrained", "thesis"),
           "gait.start_phase": ("LDS", "RDS"), "contact.check": ("off", "report", "fail"),
           "gait.reference": ("preview", "thesis"), "gait.heel_strike": ("impact", "reinit"),
           "computed_torque.distribution": ("min_norm", "contact_qp"),
           "computed_torque.contact_qp.solver": ("daqp", "quadprog", "proxsuite", "osqp")}
RANGES = {"simulation.substeps": (1, 1000)}


def _params(doc: dict, source: str) -> dict:
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: expected a mapping at the top level")
    if "/**" in doc or any(isinstance(v, dict) and "ros__parameters" in v for v in doc.values()):
        out: dict = {}
        for node, body in doc.items():
            if not isinstance(body, dict) or "ros__parameters" not in body:
                raise ConfigError(f"{source}: section {node!r} has no ros__parameters")
            _deep_update(out, body["ros__parameters"])
        return out
    return doc


def _deep_update(dst: dict, src: dict) -> None:
    for k, v in src.items():
        if isinstance(v, dict) and isinstance(dst.get(k), dict):
            _deep_update(dst[k], v)
        else:
            dst[k] = copy.deepcopy(v)


def flatten(d: dict, prefix: str = "") -> dict:
    out = {}
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, dict):
            out.update(flatten(v, key + "."))
        else:
            out[key] = v
    return out


def _check_value(key: str, value, default):
    def fail(expected):
        raise ConfigError(f"{key} = {value!r}: expected {expected}")

    if isinstance(default, bool):
        if not isinstance(value, bool):
            fail("true or false")
        return value
    if isinstance(default, (int, float)) and not isinstance(default, bool):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail("a number")
        if not math.isfinite(value):
            fail("a finite number")
        if isinstance(default, int) and not isinstance(default, bool) and key in RANGES:
            if int(value) != value:
                fail("a whole number")
            value = int(value)
        elif isinstance(default, float):
            value = float(value)
    elif isinstance(default, str):
        if not isinstance(value, str):
            fail("a string")
    elif isinstance(default, list):
        if not isinstance(value, list) or len(value) != len(default):
            fail(f"a list of {len(default)} numbers")
        for v in value:
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail(f"a list of {len(default)} finite numbers")
        value = [float(v) for v in value]
    if key in POSITIVE and not value > 0:
        fail("a value > 0")
    if key in NON_NEGATIVE and not value >= 0:
        fail("a value >= 0")
    if key in NON_NEGATIVE_LISTS and min(value) < 0:
        fail("weights >= 0")
    if key in POSITIVE_LISTS and min(value) <= 0:
        fail("weights > 0")
    if key in CHOICES:
        choices = CHOICES[key]
        norm = value.upper() if key == "gait.start_phase" else value.lower()
        if norm not in choices:
            fail("one of " + ", ".join(choices))
        value = norm
    if key in RANGES:
        lo, hi = RANGES[key]
        if not lo <= value <= hi:
            fail(f"a whole number in [{lo}, {hi}]")
    if (key in FRACTIONS or key == "computed_torque.contact_qp.friction_fraction") and not 0 < value <= 1:
        fail("a fraction in (0, 1]")
    if key.startswith("walker.inertia.") and min(value) <= 0:
        fail("positive principal inertias")
    if key.startswith("walker.mass_fraction.") or key.startswith("walker.length_fraction."):
        if not 0 < value < 1:
            fail("a fraction in (0, 1)")
    return value


def parse_override(text: str):
    """'key:=value' or 'key=value' -> (key, value parsed as YAML)."""
    sep = ":=" if ":=" in text else "="
    if sep not in text:
        raise ConfigError(f"override {text!r}: expected key:=value")
    key, raw = text.split(sep, 1)
    key = key.strip()
    try:
        value = yaml.safe_load(raw)
    except yaml.YAMLError as exc:
        raise ConfigError(f"override {text!r}: value is not valid YAML ({exc})") from None
    return key, _numbers(value)


def _numbers(value):
    """YAML 1.1 reads '1e-4' as a string; on the command line it clearly means a number."""
    if isinstance(value, list):
        return [_numbers(v) for v in value]
    if isinstance(value, str):
        try:
            return float(value)
        except ValueError:
            return value
    return value


def load_config(path=None, overrides=None, extension=None) -> dict:
    """Validated configuration (nested dict). `overrides` maps dotted keys to values.

    `extension(cfg, given) -> {section: {key: value}}`, if given, receives the keys that are not core
    keys ({dotted key: value}, from the file and the overrides) once the core keys are validated, and
    returns the sections it validated (raising ConfigError naming a key it does not know); they are
    added to the config. Without it such a key is an unknown parameter. (The control laws' own
    parameters come in this way: humanoid_gait.control.parameters.)"""
    default_path = default_config_path()
    with open(default_path) as f:
        defaults = _params(yaml.safe_load(f), str(default_path))
    cfg = copy.deepcopy(defaults)
    flat_defaults = flatten(defaults)
    user: dict = {}
    if path is not None:
        p = Path(path)
        if not p.exists():
            raise ConfigError(f"parameter file {p} does not exist")
        try:
            doc = yaml.safe_load(p.read_text())
        except yaml.YAMLError as exc:
            raise ConfigError(f"parameter file {p}: not valid YAML ({exc})") from None
        user.update(flatten(_params(doc or {}, str(p))))
    for k, v in (overrides or {}).items():
        user[k] = v
    # ROS passes node-private parameters such as use_sim_time; accept and drop them.
    for k in [k for k in user if k in ("use_sim_time",) or k.startswith("qos_overrides.")]:
        user.pop(k)
    foreign = {}
    for key, value in user.items():
        if key not in flat_defaults and extension is not None:
            foreign[key] = value
            continue
        if key not in flat_defaults:
            raise unknown_key(key, value, flat_defaults)
        value = _check_value(key, value, flat_defaults[key])
        node = cfg
        parts = key.split(".")
        for part in parts[:-1]:
            node = node[part]
        node[parts[-1]] = value
    for key, value in flatten(cfg).items():           # normalise and check the defaults too
        _check_value(key, value, flat_defaults[key])
    cfg["gait"]["start_phase"] = cfg["gait"]["start_phase"].upper()
    cfg["simulation"]["integrator"] = cfg["simulation"]["integrator"].lower()
    if extension is not None:
        for section, values in extension(cfg, foreign).items():
            if section in defaults:
                raise ConfigError(f"{section}: a core config section, not an extension's")
            cfg[section] = values
    return cfg


def unknown_key(key: str, value, known) -> ConfigError:
    """The error of a key that is not a parameter, with the nearest known key as a hint."""
    near = difflib.get_close_matches(key, list(known), n=1, cutoff=0.75)
    hint = f" (did you mean {near[0]}?)" if near else ""
    return ConfigError(f"{key} = {value!r}: unknown parameter{hint}")
