"""Controller plug-in point: pick the control law by name.

    controller = load_controller(spec, model, cfg)
    Simulation(cfg, controller=controller)     # or build_stages(cfg, controller=controller)

`spec` is one of
- None or "": the config's `simulation.controller` (config/walker.yaml: opc, the one default);
- "opc": the optimal predictive controller (control/opc.py), section `opc:`;
- "resolved_acceleration": task-space PD (control/resolved_acceleration.py), section
  `resolved_acceleration:`;
- "package.module:Class": any importable class;
- the name of an entry point in the group "humanoid_gait.controllers", e.g. in setup.py
      entry_points={"humanoid_gait.controllers": ["mine = my_pkg.ctl:MyController"]}

A controller class is built as `Class(model, cfg_section, rtol)` with cfg_section =
cfg[Class.config_section] if the class names one, else cfg[Class.name] if present, else {};
rtol = cfg["simulation"]["rank_tolerance"]. A class whose constructor also takes
`tick_period` receives cfg["simulation"]["dt"]. An object (not a class) found at the spec is
returned as is once it has `command`; a function is called like a class (a factory).
"""
from __future__ import annotations

import importlib
import importlib.metadata
import inspect
from typing import Any, Protocol, runtime_checkable

import numpy as np

ENTRY_POINT_GROUP = "humanoid_gait.controllers"
BUILTIN = {
    "opc": "humanoid_gait.control.opc:OptimalPredictiveController",
    "resolved_acceleration": "humanoid_gait.control.resolved_acceleration:ResolvedAccelerationController",
}


@runtime_checkable
class Controller(Protocol):
    """What the loop needs of a control law (the controller node's contract).

    name: short identifier (also the default config section).
    command(phase, q, qd, ref, points) -> u: phase id 0..3 (LDS, LSS, RDS, RSS); q, qd the
    joint angles [rad] and rates [rad/s] theta2..theta13 (12,); ref a gait.reference.Reference
    (desired p, v of the controlled points at t + ref.dt); points the (6, 3) key points O1,
    G1, A10, A11, O12, O13 [m]. Returns the command accelerations u [rad/s^2] (12,), zero on
    the joints the phase's chain does not use. In double support u must satisfy the
    acceleration-level loop closure (the computed-torque stage realises u as given).
    """

    name: str

    def command(self, phase, q, qd, ref, points) -> np.ndarray: ...


class ControllerLoadError(ValueError):
    """The spec could not be turned into a controller; the message says why."""


def entry_point_names() -> dict:
    """{name: EntryPoint} of the installed group humanoid_gait.controllers."""
    return {ep.name: ep for ep in importlib.metadata.entry_points(group=ENTRY_POINT_GROUP)}


def available_controllers() -> list:
    """Built-in names and entry-point names (a 'module:Class' spec works besides these)."""
    return sorted(set(BUILTIN) | set(entry_point_names()))


def _import_target(target: str, spec: str) -> Any:
    module_name, _, attr = target.partition(":")
    if not module_name or not attr:
        raise ControllerLoadError(f"controller {spec!r}: expected 'package.module:Class'")
    try:
        module = importlib.import_module(module_name)
    except Exception as exc:
        raise ControllerLoadError(
            f"controller {spec!r}: cannot import module {module_name!r}: "
            f"{type(exc).__name__}: {exc}") from exc
    obj = module
    for part in attr.split("."):
        try:
            obj = getattr(obj, part)
        except AttributeError:
            raise ControllerLoadError(
                f"controller {spec!r}: module {module_name!r} has no attribute {attr!r}") from None
    return obj


def resolve(spec: str) -> Any:
    """The class (or factory/object) a spec names, without building it."""
    spec = str(spec).strip()
    if spec in BUILTIN:
        return _import_target(BUILTIN[spec], spec)
    if ":" in spec:
        return _import_target(spec, spec)
    eps = entry_point_names()
    if spec in eps:
        try:
            return eps[spec].load()
        except Exception as exc:
            raise ControllerLoadError(
                f"controller {spec!r}: entry point {eps[spec].value!r} in group "
                f"{ENTRY_POINT_GROUP!r} failed to load: {type(exc).__name__}: {exc}") from exc
    raise ControllerLoadError(
        f"unknown controller {spec!r}; available: {', '.join(available_controllers())} "
        f"(or 'package.module:Class', or an entry point in group {ENTRY_POINT_GROUP!r})")


def _section_name(target) -> str | None:
    return getattr(target, "config_section", None) or getattr(target, "name", None)


def load_controller(spec: str | None, model, cfg: dict) -> Controller:
    """Build the controller `spec` names (None or "": cfg's simulation.controller) for `model` from
    the full config `cfg`."""
    if spec is None or str(spec).strip() == "":
        spec = cfg["simulation"]["controller"]
    label = spec
    target = resolve(spec)
    if not callable(target) and not inspect.isclass(target):
        controller = target                                   # a ready-made object
    else:
        if inspect.isclass(target) and not callable(getattr(target, "command", None)):
            raise ControllerLoadError(
                f"controller {label!r}: {target.__module__}.{target.__qualname__} has no "
                f"command(phase, q, qd, ref, points) method")
        sim = cfg.get("simulation", {}) if isinstance(cfg, dict) else {}
        rtol = float(sim.get("rank_tolerance", 1e-9))
        section_name = _section_name(target)
        section = cfg.get(section_name, {}) if isinstance(cfg, dict) and section_name else {}
        kwargs = {}
        try:
            params = inspect.signature(target).parameters
        except (TypeError, ValueError):
            params = {}
        if "tick_period" in params and "dt" in sim:
            kwargs["tick_period"] = float(sim["dt"])
        try:
            controller = target(model, section, rtol, **kwargs)
        except ControllerLoadError:
            raise
        except Exception as exc:
            raise ControllerLoadError(
                f"controller {label!r}: constructing {getattr(target, '__qualname__', target)!r}"
                f"(model, cfg[{section_name!r}], rtol) failed: {type(exc).__name__}: {exc}") from exc
    if not callable(getattr(controller, "command", None)):
        raise ControllerLoadError(
            f"controller {label!r}: {type(controller).__qualname__} has no "
            f"command(phase, q, qd, ref, points) method")
    if not getattr(controller, "name", None):
        raise ControllerLoadError(f"controller {label!r}: {type(controller).__qualname__} has no name")
    return controller
