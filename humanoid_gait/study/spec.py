"""The study file: base config, parameters to vary, sampling, run length, seed; and its trials.

    name: body-envelope-opc
    base:
      walker_config: ../walker.yaml     # a core config file (relative to the study file); default walker.yaml
      overrides: {simulation.controller: opc}
    parameters:                         # any config key; `key[i]` / `key[a:b]` set list elements
      walker.mass: {low: 40, high: 100, num: 4}          # grid: num points from low to high (log: true)
      walker.height: {values: [1.4, 1.7, 2.0]}
      opc.r_ss: {low: 0.3, high: 3, log: true, scale: true}   # scale: the value multiplies the base value
    sampling: grid                      # grid (every combination) | random | lhs (Latin hypercube)
    samples: 16                         # random / lhs: how many points
    repeats: 1                          # trials per point (each its own seed)
    seed: 1
    run: {cycles: 2}                    # or {seconds: 3.0}; max_seconds: the stall limit; graph_every: K
    metrics: [cost_of_transport, tracking_rms_m]   # the metric columns to keep (default: all)
    tune: {...}                         # humanoid-gait tune only (study/tune.py)

Every trial's overrides are checked by config.load_config before anything runs (a wrong key or
value is a ConfigError naming it). A trial's seed is drawn from (seed, point, repeat) alone, so it
does not depend on the engine, the number of workers or the order in which trials finish.
"""
from __future__ import annotations

import copy
import hashlib
import itertools
import json
import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError, default_config_path, flatten, load_config, read_yaml_file
from ..model.names import JOINT_NAMES
from ..runner.signals import REF_LABELS

# the metrics a trial row holds (study/trial.py computes them; a study file may name a subset)
METRIC_COLUMNS = (["cycles", "ticks", "distance_m", "duration_s", "speed_m_s", "tracking_rms_m"]
                  + [f"tracking_rms.{lab}" for lab in REF_LABELS]
                  + ["peak_torque_max_Nm"] + [f"peak_torque.{j}" for j in JOINT_NAMES]
                  + ["mechanical_work_J", "positive_work_J", "cost_of_transport", "contact_feasible_fraction",
                     "contact_max_load_change_bw_per_tick", "contact_first_violation_tick",
                     "contact_min_cop_margin_m", "contact_max_friction_demand", "contact_max_yaw_demand",
                     "contact_min_normal_force_bw"])


SAMPLINGS = ("grid", "random", "lhs")
TOP_KEYS = {"name", "base", "parameters", "sampling", "samples", "repeats", "seed", "run", "metrics", "tune",
            "report"}
RUN_KEYS = {"cycles", "seconds", "max_seconds", "graph_every", "graph_args", "evaluator", "options"}
PARAM_KEYS = {"values", "low", "high", "num", "log", "integer", "scale"}
ELEMENT = re.compile(r"^(?P<key>[^\[\]]+)(\[(?P<a>\d+)(?P<colon>:(?P<b>\d+))?\])?$")


class StudyError(ConfigError):
    """The study file is wrong; the message names the key and what was expected."""


@dataclass
class Parameter:
    """One varied parameter: a config key (or list elements of one) and its values or range."""

    name: str                         # as written in the study file, e.g. opc.h_ss[3]
    key: str                          # the config key, e.g. opc.h_ss
    index: slice | None = None        # list elements it sets
    values: list | None = None
    low: float | None = None
    high: float | None = None
    num: int | None = None
    log: bool = False
    integer: bool = False
    scale: bool = False

    def grid(self) -> list:
        if self.values is not None:
            return list(self.values)
        if self.num is None:
            raise StudyError(f"parameters.{self.name}: grid sampling needs values or num")
        pts = (np.geomspace if self.log else np.linspace)(self.low, self.high, self.num)
        return [self._cast(float(f"{v:.12g}")) for v in pts]     # 1.6, not 1.5999999999999999

    def from_unit(self, u: float):
        """The value at u in [0, 1) of the parameter's range (a choice among its values)."""
        if self.values is not None:
            return self.values[min(int(u * len(self.values)), len(self.values) - 1)]
        if self.log:
            return self._cast(float(np.exp(np.log(self.low) + u * (np.log(self.high) - np.log(self.low)))))
        return self._cast(self.low + u * (self.high - self.low))

    def _cast(self, v):
        return int(round(v)) if self.integer else float(v)


@dataclass
class Trial:
    trial: int
    point: int
    repeat: int
    seed: int
    params: dict                      # name -> value


@dataclass
class Study:
    name: str
    path: Path | None
    walker_config: Path | None
    base_overrides: dict
    parameters: list
    sampling: str = "grid"
    samples: int = 0
    repeats: int = 1
    seed: int = 0
    run: dict = field(default_factory=dict)
    metrics: list | None = None
    tune: dict = field(default_factory=dict)
    raw: dict = field(default_factory=dict)

    # --- the trials -------------------------------------------------------------------------------
    def points(self) -> list[dict]:
        """The parameter points, in a fixed order (grid: the last parameter varies fastest)."""
        if not self.parameters:
            return [{}]
        names = [p.name for p in self.parameters]
        if self.sampling == "grid":
            return [dict(zip(names, combo)) for combo in itertools.product(*(p.grid() for p in self.parameters))]
        rng = np.random.default_rng(self.seed)
        if self.sampling == "random":
            units = rng.random((self.samples, len(self.parameters)))
        else:
            from scipy.stats import qmc          # the Latin hypercube; scipy is a core dependency
            units = qmc.LatinHypercube(d=len(self.parameters), seed=rng).random(self.samples)
        return [{p.name: p.from_unit(float(u)) for p, u in zip(self.parameters, row)} for row in units]

    def trials(self) -> list[Trial]:
        out = []
        for i, point in enumerate(self.points()):
            for r in range(self.repeats):
                out.append(Trial(trial=len(out), point=i, repeat=r, seed=trial_seed(self.seed, i, r), params=point))
        return out

    # --- configs ----------------------------------------------------------------------------------
    def base_config(self) -> dict:
        if "_base" not in self.__dict__:         # loaded once: every trial's overrides resolve against it
            self.__dict__["_base"] = load_config(self.walker_config, self.base_overrides)
        return copy.deepcopy(self.__dict__["_base"])

    def overrides_for(self, params: dict, base: dict | None = None) -> dict:
        """The config overrides of a point: the base overrides and each parameter's value (list
        elements and scaled values resolved against the base config)."""
        flat = flatten(base if base is not None else self.base_config())
        out = dict(self.base_overrides)
        by_name = {p.name: p for p in self.parameters}
        for name, value in params.items():
            p = by_name.get(name)
            if p is None:                          # a tuned or plug-in key set directly
                out[name] = value
                continue
            current = copy.deepcopy(out.get(p.key, flat[p.key]))
            out[p.key] = apply_value(p, current, value)
        return out

    def config_for(self, params: dict, base: dict | None = None) -> dict:
        return load_config(self.walker_config, self.overrides_for(params, base))

    def digest(self) -> str:
        """Identifies the study's trials (what resuming checks): the file's content, resolved paths."""
        body = json.dumps({"raw": self.raw, "walker_config": str(self.walker_config)}, sort_keys=True, default=str)
        return hashlib.sha256(body.encode()).hexdigest()[:16]

    def run_length(self) -> dict:
        """{'cycles': n} or {'duration': s} (plus max_duration) for Simulation.run."""
        out = {}
        if self.run.get("seconds"):
            out = {"cycles": None, "duration": float(self.run["seconds"])}
        else:
            out = {"cycles": int(self.run.get("cycles", 2)), "duration": None}
        if self.run.get("max_seconds"):
            out["max_duration"] = float(self.run["max_seconds"])
        return out


def trial_seed(seed: int, point: int, repeat: int) -> int:
    return int(np.random.SeedSequence([int(seed), int(point), int(repeat)]).generate_state(1, np.uint32)[0])


def apply_value(p: Parameter, current, value):
    """The config value with the parameter's value applied (elements, scaling)."""
    if isinstance(current, list):
        idx = p.index if p.index is not None else slice(None)
        new = list(current)
        seg = new[idx]
        new[idx] = [c * value for c in seg] if p.scale else [value] * len(seg)
        return new
    if p.index is not None:
        raise StudyError(f"parameters.{p.name}: {p.key} is not a list")
    return current * value if p.scale else value


def _number(where: str, v, positive=False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
        raise StudyError(f"{where} = {v!r}: expected a finite number")
    if positive and v <= 0:
        raise StudyError(f"{where} = {v!r}: expected a number > 0")
    return float(v)


def _parameter(name: str, body, flat: dict) -> Parameter:
    where = f"parameters.{name}"
    m = ELEMENT.match(str(name))
    if not m:
        raise StudyError(f"{where}: expected a config key, key[i] or key[a:b]")
    key = m["key"].strip()
    if key not in flat:
        import difflib
        near = difflib.get_close_matches(key, list(flat), n=1, cutoff=0.75)
        raise StudyError(f"{where}: unknown config key {key!r}" + (f" (did you mean {near[0]}?)" if near else ""))
    index = None
    if m["a"] is not None:
        if not isinstance(flat[key], list):
            raise StudyError(f"{where}: {key} is not a list (no [index])")
        a = int(m["a"])
        b = int(m["b"]) if m["colon"] else a + 1
        if not 0 <= a < b <= len(flat[key]):
            raise StudyError(f"{where}: index out of range for {key} ({len(flat[key])} entries)")
        index = slice(a, b)
    if isinstance(body, list):
        body = {"values": body}
    if not isinstance(body, dict):
        raise StudyError(f"{where}: expected a list of values or a mapping with values or low/high")
    unknown = set(body) - PARAM_KEYS
    if unknown:
        raise StudyError(f"{where}: unknown field(s) {sorted(unknown)} (expected {sorted(PARAM_KEYS)})")
    p = Parameter(name=str(name), key=key, index=index, log=bool(body.get("log", False)),
                  integer=bool(body.get("integer", False)), scale=bool(body.get("scale", False)))
    if "values" in body:
        if not isinstance(body["values"], list) or not body["values"]:
            raise StudyError(f"{where}.values: expected a non-empty list")
        p.values = list(body["values"])
    else:
        if "low" not in body or "high" not in body:
            raise StudyError(f"{where}: expected values, or low and high")
        p.low = _number(f"{where}.low", body["low"], positive=p.log)
        p.high = _number(f"{where}.high", body["high"], positive=p.log)
        if not p.low < p.high:
            raise StudyError(f"{where}: low {p.low} must be below high {p.high}")
        if "num" in body:
            if isinstance(body["num"], bool) or not isinstance(body["num"], int) or body["num"] < 1:
                raise StudyError(f"{where}.num = {body['num']!r}: expected a whole number >= 1")
            p.num = int(body["num"])
    return p


def _resolve_path(text: str, study_dir: Path) -> Path:
    for cand in (study_dir / text, Path(text), default_config_path().parent / text):
        if cand.is_file():
            return cand.resolve()
    raise StudyError(f"base.walker_config: {text} not found (relative to {study_dir}, the working directory "
                     f"or {default_config_path().parent})")


def load_study(path) -> Study:
    """The study of a file (StudyError naming what is wrong); every point's config is checked."""
    p = Path(path)
    if not p.is_file():
        raise StudyError(f"study file {p} does not exist")
    try:
        raw = read_yaml_file(p, "study file") or {}         # the one bounded YAML loader
    except ConfigError as exc:
        raise StudyError(str(exc)) from None
    return study_from_dict(raw, p)


def study_from_dict(raw: dict, path: Path | None = None, check: bool = True) -> Study:
    if not isinstance(raw, dict):
        raise StudyError("study: expected a mapping at the top level")
    unknown = set(raw) - TOP_KEYS
    if unknown:
        raise StudyError(f"study: unknown key(s) {sorted(unknown)} (expected {sorted(TOP_KEYS)})")
    study_dir = path.parent if path is not None else Path.cwd()
    base = raw.get("base") or {}
    if not isinstance(base, dict) or set(base) - {"walker_config", "overrides"}:
        raise StudyError("base: expected a mapping with walker_config and/or overrides")
    walker = _resolve_path(str(base["walker_config"]), study_dir) if base.get("walker_config") else None
    overrides = dict(base.get("overrides") or {})
    try:
        base_cfg = load_config(walker, overrides)
    except ConfigError as exc:
        raise StudyError(f"base: {exc}") from None
    flat = flatten(base_cfg)
    params_raw = raw.get("parameters") or {}
    if not isinstance(params_raw, dict):
        raise StudyError("parameters: expected a mapping of config key -> values or range")
    parameters = [_parameter(k, v, flat) for k, v in params_raw.items()]
    sampling = str(raw.get("sampling", "grid"))
    if sampling not in SAMPLINGS:
        raise StudyError(f"sampling = {sampling!r}: expected one of {', '.join(SAMPLINGS)}")
    samples = raw.get("samples", 0)
    if sampling != "grid" and (isinstance(samples, bool) or not isinstance(samples, int) or samples < 1):
        raise StudyError(f"samples = {samples!r}: {sampling} sampling needs a whole number >= 1")
    for k in ("repeats", "seed"):
        v = raw.get(k, 1 if k == "repeats" else 0)
        if isinstance(v, bool) or not isinstance(v, int) or v < (1 if k == "repeats" else 0):
            raise StudyError(f"{k} = {v!r}: expected a whole number >= {1 if k == 'repeats' else 0}")
    run = dict(raw.get("run") or {})
    bad = set(run) - RUN_KEYS
    if bad:
        raise StudyError(f"run: unknown key(s) {sorted(bad)} (expected {sorted(RUN_KEYS)})")
    if run.get("cycles") is not None and run.get("seconds"):
        raise StudyError("run: give cycles or seconds, not both")
    for k in ("cycles", "graph_every"):
        if k in run and (isinstance(run[k], bool) or not isinstance(run[k], int) or run[k] < 0):
            raise StudyError(f"run.{k} = {run[k]!r}: expected a whole number >= 0")
    for k in ("seconds", "max_seconds"):
        if k in run:
            _number(f"run.{k}", run[k], positive=True)
    metrics = raw.get("metrics")
    if metrics is not None:
        if not isinstance(metrics, list) or not all(isinstance(m, str) for m in metrics):
            raise StudyError("metrics: expected a list of metric names (default: all)")
        if not run.get("evaluator"):
            unknown_metrics = [m for m in metrics if m not in METRIC_COLUMNS]
            if unknown_metrics:
                raise StudyError(f"metrics: unknown metric(s) {unknown_metrics} (expected some of "
                                 f"{', '.join(METRIC_COLUMNS)})")
    study = Study(name=str(raw.get("name") or (path.stem if path else "study")), path=path, walker_config=walker,
                  base_overrides=overrides, parameters=parameters, sampling=sampling, samples=int(samples or 0),
                  repeats=int(raw.get("repeats", 1)), seed=int(raw.get("seed", 0)), run=run,
                  metrics=metrics, tune=dict(raw.get("tune") or {}), raw=raw)
    gridless = [p.name for p in parameters if p.values is None and p.num is None]
    if sampling == "grid" and gridless:
        if not study.tune:                       # a tune-only file needs no grid
            raise StudyError(f"parameters.{gridless[0]}: grid sampling needs values or num")
        return study
    if check and not run.get("evaluator"):       # the in-process runner: every point's config must load
        for point in study.points() if sampling == "grid" else study.points()[:1]:
            try:
                study.config_for(point, base_cfg)
            except ConfigError as exc:
                raise StudyError(f"parameters {point}: {exc}") from None
    return study
