"""A control law's own parameters, `<law>.<key>`: resolved and validated with the core config.

A law declares them (control/api.py Parameter); they are set on the command line (`task_pd.wn:=20`)
or in the walker config file (a `task_pd:` section) and validated before anything starts, with the
core config's messages (`task_pd.wn = -1.0: expected a number >= 0`). The resolved values become the
config section `<law>` (so the bag's config metadata records them) and the law reads them as
ControlContext.parameters. The built-in laws keep their sections in the core config (`opc:`,
`resolved_acceleration:`; config/walker.yaml), named by their `config_section`.

    cfg = load_run_config(path, overrides, controller="task_pd")    # the entry points call this
"""
from __future__ import annotations

from ..config import ConfigError, flatten, load_config, unknown_key
from .api import declared, law_values
from .registry import BUILTIN, ControllerLoadError, entry_point_names, resolve


def _law_namespaces(spec: str) -> dict:
    """{namespace: law class}: the chosen law's, then the installed entry points' (loaded on demand)."""
    target = resolve(spec)
    out = {}
    if getattr(target, "name", None):
        out[target.name] = target
    return out


def law_sections(cfg: dict, given: dict, controller: str | None = None) -> dict:
    """The config sections of the laws' own parameters: the chosen law's (all its declared parameters,
    defaults filled in) and any other installed law's that `given` ({dotted key: value}) sets.
    A key of no law is an unknown parameter, as a core key would be."""
    spec = str(controller or cfg["simulation"]["controller"]).strip()
    try:
        laws = _law_namespaces(spec)
    except ControllerLoadError as error:
        raise ConfigError(str(error)) from None
    grouped: dict[str, dict] = {}
    for key, value in given.items():
        ns, _, rest = key.partition(".")
        if ns not in laws and ns not in BUILTIN and rest:
            eps = entry_point_names()
            if ns in eps:
                try:
                    laws[ns] = resolve(ns)
                except ControllerLoadError as error:
                    raise ConfigError(str(error)) from None
        target = laws.get(ns)
        if target is None or not rest or not declared(target) or getattr(target, "config_section", None):
            known = list(flatten(cfg)) + [f"{n}.{k}" for n, t in laws.items() for k in declared(t)]
            raise unknown_key(key, value, known)
        grouped.setdefault(ns, {})[rest] = value
    sections = {}
    for ns, target in laws.items():
        if declared(target) and not getattr(target, "config_section", None) and (ns == getattr(
                resolve(spec), "name", None) or ns in grouped):
            sections[ns] = law_values(target, grouped.get(ns), ns)
    return sections


def load_run_config(path=None, overrides=None, controller: str | None = None) -> dict:
    """The core config (humanoid_gait.config.load_config) with the control laws' own parameters.
    controller "external" (bringup: a node of the user's takes the controller's place) brings its own
    law: the config's simulation.controller stands for it here."""
    if str(controller or "").strip() == "external":
        controller = None
    return load_config(path, overrides, extension=lambda cfg, given: law_sections(cfg, given, controller))
