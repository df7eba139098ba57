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
import re
from pathlib import Path

import yaml


class ConfigError(ValueError):
    """A parameter file or override is wrong; the message names key, value and expectation."""


# --- the one YAML loader of the product (config files, node parameter files, overrides) --------------
YAML_MAX_BYTES = 256 << 10      # a parameter file is a few kB (config/walker.yaml: 10 kB, 394 nodes)
YAML_MAX_NODES = 10_000         # nodes of the document with every alias expanded (PyYAML: ~60 µs each)
YAML_MAX_DEPTH = 64             # nesting, aliases expanded
# YAML 1.2 floats that YAML 1.1 (PyYAML) reads as strings: 1e6, 1.0e6, .5e-3 (1.0e+6 it reads already)
_EXPONENT_FLOAT = re.compile(r"^[-+]?(?:[0-9][0-9_]*(?:\.[0-9_]*)?|\.[0-9_]+)[eE][-+]?[0-9]+$")


class _YamlBound(yaml.YAMLError):
    """The document exceeds the loader's bounds (alias expansion, depth)."""


class _BoundedLoader(yaml.SafeLoader):
    """SafeLoader that counts each node with its aliases expanded while composing, so an alias bomb
    (a few bytes that expand to billions of nodes) is refused before anything is built from it."""

    def __init__(self, stream):
        super().__init__(stream)
        self._size: dict[int, tuple[int, int]] = {}      # id(node) -> (expanded nodes, height)
        self._depth = 0
        self._aliases = 0

    def compose_node(self, parent, index):
        alias = self.check_event(yaml.AliasEvent)
        self._aliases += bool(alias)
        self._depth += 1
        if self._depth > YAML_MAX_DEPTH:
            raise _YamlBound(f"nested deeper than {YAML_MAX_DEPTH} levels")
        try:
            node = super().compose_node(parent, index)
        finally:
            self._depth -= 1
        if alias:
            if id(node) not in self._size:
                raise _YamlBound("an alias refers to the node that contains it (a recursive alias)")
            count, height = self._size[id(node)]
        elif isinstance(node, yaml.ScalarNode):
            count, height = 1, 0
        else:
            children = [c for pair in node.value for c in pair] if isinstance(node, yaml.MappingNode) \
                else node.value
            sizes = [self._size[id(c)] for c in children]
            count = 1 + sum(n for n, _ in sizes)
            height = 1 + max((h for _, h in sizes), default=0)
        if count > YAML_MAX_NODES:
            raise _YamlBound(f"its aliases expand to more than {YAML_MAX_NODES} nodes (an alias bomb?)"
                             if self._aliases else f"more than {YAML_MAX_NODES} nodes, no parameter file is that large")
        if self._depth + height > YAML_MAX_DEPTH:
            raise _YamlBound(f"nested deeper than {YAML_MAX_DEPTH} levels (aliases expanded)")
        self._size[id(node)] = (count, height)
        return node


_BoundedLoader.add_implicit_resolver("tag:yaml.org,2002:float", _EXPONENT_FLOAT, list("-+0123456789."))


def parse_yaml(text: str, source: str):
    """The YAML document `text`, bounded in size, alias expansion and depth; ConfigError naming
    `source` (a file, an option) and what is wrong, in one line."""
    if len(text) > YAML_MAX_BYTES:
        raise ConfigError(f"{source}: {len(text)} characters, more than the {YAML_MAX_BYTES} a parameter "
                          f"file may have")
    loader = _BoundedLoader(text)
    try:
        return loader.get_single_data()
    except _YamlBound as error:
        raise ConfigError(f"{source}: refused: {error}") from None
    except yaml.YAMLError as error:
        detail = " ".join(str(error).split())
        raise ConfigError(f"{source}: not valid YAML ({detail[:200]})") from None
    except RecursionError:
        raise ConfigError(f"{source}: refused: nested too deeply") from None
    finally:
        loader.dispose()


def read_yaml_file(path, what: str = "parameter file"):
    """The YAML document of the file at `path` (parse_yaml's bounds), which must exist, be a regular
    file of UTF-8 text and not be empty; ConfigError naming `what` and the file otherwise."""
    p = Path(path)
    source = f"{what} {p}"
    if not p.exists():
        raise ConfigError(f"{source}: does not exist")
    if not p.is_file():
        raise ConfigError(f"{source}: not a regular file")
    try:
        with open(p, "rb") as f:
            data = f.read(YAML_MAX_BYTES + 1)
    except OSError as error:
        raise ConfigError(f"{source}: cannot be read ({error.strerror or error})") from None
    if len(data) > YAML_MAX_BYTES:
        raise ConfigError(f"{source}: larger than {YAML_MAX_BYTES} bytes, no parameter file")
    if data.startswith((b"\xff\xfe", b"\xfe\xff")):
        raise ConfigError(f"{source}: UTF-16 text; expected UTF-8")
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as error:
        raise ConfigError(f"{source}: not UTF-8 text (byte {data[error.start]:#04x} at offset {error.start}; "
                          f"a binary file?)") from None
    if "\x00" in text:
        raise ConfigError(f"{source}: holds NUL bytes (a binary file?), not YAML text")
    if not text.strip() or all(not line.strip() or line.lstrip().startswith("#") for line in text.splitlines()):
        raise ConfigError(f"{source}: empty (no parameters)")
    return parse_yaml(text.removeprefix("\ufeff"), source)


def brief(value, limit: int = 80) -> str:
    """repr(value), cut to `limit` characters: messages stay one short line whatever was given."""
    text = repr(value) if not isinstance(value, (list, dict)) or _small(value) else None
    if text is None:
        text = f"<a {type(value).__name__} of {len(value)} items>"
    return text if len(text) <= limit else text[:limit - 3] + "..."


def _small(value, budget: int = 200) -> bool:
    stack, seen = [value], 0
    while stack:
        item = stack.pop()
        seen += 1
        if seen > budget:
            return False
        if isinstance(item, dict):
            stack.extend(item.keys())
            stack.extend(item.values())
        elif isinstance(item, list):
            stack.extend(item)
    return True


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
                "gait.zmp_heel", "gait.zmp_toe", "gait.swing_zmp_gain", "gait.heel_rise_delay",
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


def _params(doc, source: str) -> dict:
    """The parameters of a ROS 2 parameter file's document: `<node or /**>: ros__parameters: {...}`
    sections, merged in file order."""
    if not isinstance(doc, dict):
        raise ConfigError(f"{source}: expected sections '<node>: ros__parameters: {{...}}' at the top level, "
                          f"got a {type(doc).__name__}")
    out: dict = {}
    for node, body in doc.items():
        if not isinstance(body, dict) or "ros__parameters" not in body:
            raise ConfigError(f"{source}: section {brief(node)} has no ros__parameters")
        if not isinstance(body["ros__parameters"], dict):
            raise ConfigError(f"{source}: section {brief(node)}: ros__parameters is no mapping of parameters")
        _deep_update(out, body["ros__parameters"])
    return out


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
        raise ConfigError(f"{key} = {brief(value)}: expected {expected}")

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
    """'key:=value' or 'key=value' -> (key, value parsed as YAML by the one bounded loader)."""
    sep = ":=" if ":=" in text else "="
    if sep not in text:
        raise ConfigError(f"override {brief(text)}: expected key:=value")
    key, raw = text.split(sep, 1)
    key = key.strip()
    return key, parse_yaml(raw, f"override {key}{sep}") if raw != "" else ""


def load_config(path=None, overrides=None, extension=None) -> dict:
    """Validated configuration (nested dict). `overrides` maps dotted keys to values.

    `extension(cfg, given) -> {section: {key: value}}`, if given, receives the keys that are not core
    keys ({dotted key: value}, from the file and the overrides) once the core keys are validated, and
    returns the sections it validated (raising ConfigError naming a key it does not know); they are
    added to the config. Without it such a key is an unknown parameter. (The control laws' own
    parameters come in this way: humanoid_gait.control.parameters.)"""
    default_path = default_config_path()
    defaults = _params(read_yaml_file(default_path, "default config"), str(default_path))
    cfg = copy.deepcopy(defaults)
    flat_defaults = flatten(defaults)
    user: dict = {}
    if path is not None:
        user.update(flatten(_params(read_yaml_file(path), f"parameter file {path}")))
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
    if cfg["gait"]["heel_rise_delay"] >= cfg["gait"]["t_ds"]:
        raise ConfigError(f"gait.heel_rise_delay = {cfg['gait']['heel_rise_delay']:g}: expected less than "
                          f"gait.t_ds = {cfg['gait']['t_ds']:g} (the heel must rise within double support)")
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
    return ConfigError(f"{key} = {brief(value)}: unknown parameter{hint}")


# The bodies the gait is tested for (test/test_gait_feasible.py walks this grid of mass and height):
# outside it a run may start, but nothing says it walks. The command lines refuse such a body unless
# --allow-untested is given; load_config accepts it (a parameter study sweeps beyond it in-process).
TESTED_MASS = (45.0, 90.0)          # [kg], walker.mass
TESTED_HEIGHT = (1.45, 1.90)        # [m], walker.height
ALLOW_UNTESTED = "--allow-untested"


def untested_body(cfg: dict) -> list[str]:
    """What of the configuration's body lies outside the tested range (TESTED_MASS, TESTED_HEIGHT,
    gravity > 0), one phrase each; [] for a tested body."""
    walker = cfg["walker"]
    out = []
    for key, (low, high), unit in (("mass", TESTED_MASS, "kg"), ("height", TESTED_HEIGHT, "m")):
        if not low <= walker[key] <= high:
            out.append(f"walker.{key} = {walker[key]:g}: outside the tested range {low:g}-{high:g} {unit}")
    if not walker["gravity"] > 0:
        out.append(f"walker.gravity = {walker['gravity']:g}: the gait needs gravity > 0")
    return out


def check_tested_body(cfg: dict) -> None:
    """ConfigError (one line) if the body is outside the tested range (untested_body): for the command
    lines, which run it only with --allow-untested."""
    problems = untested_body(cfg)
    if problems:
        raise ConfigError(f"{'; '.join(problems)} (pass {ALLOW_UNTESTED} to run it anyway)")
