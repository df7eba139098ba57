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

A law of the control-law API (control/api.py: update and configure) is built as `Class()` and
configured with its ControlContext (its parameters: the config section `Class.config_section` of a
built-in, else its declared parameters resolved as `<name>.<key>`, control/parameters.py);
`build_law` wraps it in the loop's stage (control/law_stage.py).

A class of the earlier interface (command(phase, q, qd, ref, points)) is built as
`Class(model, cfg_section, rtol)` with cfg_section =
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

from ..errors import GaitError
from .api import declared, law_values

ENTRY_POINT_GROUP = "humanoid_gait.controllers"
TORQUE_STAGE_GROUP = "humanoid_gait.torque_stages"
BUILTIN = {
    "opc": "humanoid_gait.control.opc:OptimalPredictiveController",
    "resolved_acceleration": "humanoid_gait.control.resolved_acceleration:ResolvedAccelerationController",
}


@runtime_checkable
class Controller(Protocol):
    """The earlier interface of a control law (still accepted: control/law_stage.py LegacyLaw wraps
    it; a new law implements control/api.py ControlLaw).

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


def is_law(target) -> bool:
    """A law of the API of control/api.py (update/configure), as opposed to the earlier command()."""
    return callable(getattr(target, "update", None)) and callable(getattr(target, "configure", None))


def build_law(spec, model, cfg: dict):
    """The control stage (control/law_stage.py LawStage) of `spec`: a registry spec (None or "": cfg's
    simulation.controller), a law object or an object of the earlier interface; the law configured
    with its ControlContext."""
    from .context import ControlContext
    from .law_stage import LawStage, LegacyLaw
    context = None
    if spec is None or isinstance(spec, str):
        law, context = _load(spec, model, cfg)
        label = spec or cfg["simulation"]["controller"]
    else:
        law = spec
        label = getattr(law, "name", type(law).__name__)
    if not is_law(law):
        law = LegacyLaw(law)
    if context is None:
        context = getattr(law, "context", None)        # a law object configured by its maker
    if not isinstance(context, ControlContext):
        context = ControlContext.from_config(model, cfg, _parameters(law, cfg), law.name)
        _configure(law, context, label)
    interface = getattr(law, "command_interface", "acceleration")
    if interface not in ("acceleration", "effort"):
        raise ControllerLoadError(f"controller {label!r}: command_interface = {interface!r}; expected "
                                  f"'acceleration' or 'effort'")
    return LawStage(law, context, str(label))


def _parameters(law, cfg) -> dict:
    section = getattr(law, "config_section", None)
    if section:                                  # the built-in laws: a core config section
        return dict(cfg.get(section, {}))
    if declared(law):
        return law_values(law, cfg.get(law.name), law.name)
    return {}


def _configure(law, context, label) -> None:
    try:
        law.configure(context)
    except (ControllerLoadError, GaitError):
        raise
    except Exception as exc:
        raise ControllerLoadError(f"controller {label!r}: configure failed: {type(exc).__name__}: {exc}") from exc


def load_controller(spec: str | None, model, cfg: dict) -> Controller:
    """Build the controller `spec` names (None or "": cfg's simulation.controller) for `model` from
    the full config `cfg`: a law of control/api.py is built as Class() and configured; a class of the
    earlier interface as described in the module docstring."""
    return _load(spec, model, cfg)[0]


def _load(spec, model, cfg: dict) -> tuple:
    """(law or earlier-interface object, its configured ControlContext or None)."""
    if spec is None or str(spec).strip() == "":
        spec = cfg["simulation"]["controller"]
    label = spec
    target = resolve(spec)
    if not callable(target) and not inspect.isclass(target):
        controller = target                                   # a ready-made object
        if is_law(controller):
            return controller, None
    elif inspect.isclass(target) and is_law(target):
        from .context import ControlContext
        try:
            controller = target()
        except Exception as exc:
            raise ControllerLoadError(f"controller {label!r}: constructing {target.__qualname__}() failed: "
                                      f"{type(exc).__name__}: {exc}") from exc
        if not getattr(controller, "name", None):
            raise ControllerLoadError(f"controller {label!r}: {target.__qualname__} has no name")
        context = ControlContext.from_config(model, cfg, _parameters(controller, cfg), controller.name)
        _configure(controller, context, label)
        return controller, context
    else:
        if inspect.isclass(target) and not callable(getattr(target, "command", None)):
            raise ControllerLoadError(
                f"controller {label!r}: {target.__module__}.{target.__qualname__} has no "
                f"update(tick, t, dt, phase, state, reference) method (control/api.py; nor the earlier "
                f"command(phase, q, qd, ref, points))")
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
    if not callable(getattr(controller, "command", None)) and not is_law(controller):
        raise ControllerLoadError(
            f"controller {label!r}: {type(controller).__qualname__} has no "
            f"command(phase, q, qd, ref, points) method")
    if not getattr(controller, "name", None):
        raise ControllerLoadError(f"controller {label!r}: {type(controller).__qualname__} has no name")
    return controller, None


def load_torque_stage(spec: str, model, cfg: dict):
    """The computed-torque stage `computed_torque.stage` names ('package.module:Class' or an entry point
    of group humanoid_gait.torque_stages), built as Class(model, cfg) (the full config); it must have
    compute(phase, q, qd, u) -> torques (12,) [N m] (the built-in: control/computed_torque.py)."""
    spec = str(spec).strip()
    eps = {ep.name: ep for ep in importlib.metadata.entry_points(group=TORQUE_STAGE_GROUP)}
    try:
        target = eps[spec].load() if spec in eps else _import_target(spec, spec)
    except ControllerLoadError as exc:
        raise ControllerLoadError(f"computed_torque.stage: {exc}") from exc
    except Exception as exc:
        raise ControllerLoadError(f"computed_torque.stage {spec!r}: entry point failed to load: "
                                  f"{type(exc).__name__}: {exc}") from exc
    try:
        stage = target(model, cfg)
    except Exception as exc:
        raise ControllerLoadError(f"computed_torque.stage {spec!r}: constructing it (model, cfg) failed: "
                                  f"{type(exc).__name__}: {exc}") from exc
    if not callable(getattr(stage, "compute", None)):
        raise ControllerLoadError(f"computed_torque.stage {spec!r}: {type(stage).__qualname__} has no "
                                  f"compute(phase, q, qd, u) method")
    return stage


def command_interface_of(spec: str | None, cfg: dict) -> str:
    """The command interface ("acceleration" or "effort") of the law `spec` names, without building it."""
    return law_identity(spec, cfg)[1]


def law_identity(spec: str | None, cfg: dict) -> tuple[str, str]:
    """(name, command interface) of the law `spec` names (None: simulation.controller), without building it.
    "external" (a node of the user's in the controller's place) stands for simulation.controller: set
    it to a law of the external node's interface when that is effort."""
    if str(spec or "").strip() == "external":
        spec = None
    spec = spec or cfg["simulation"]["controller"]
    target = resolve(spec)
    interface = getattr(target, "command_interface", "acceleration") if is_law(target) else "acceleration"
    return str(getattr(target, "name", "") or spec), interface
