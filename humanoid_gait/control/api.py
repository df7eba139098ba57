"""The control-law API: what a law declares, what it is given, what it returns (docs/stage_api.md).

A law is a class (think of a ros2_control controller, or a Drake system with declared ports):

    class MyLaw(ControlLaw):
        name = "my_law"                          # its parameters are my_law.<key>
        command_interface = "acceleration"       # or "effort"
        parameters = (Parameter("wn", float, 20.0, (0.0, None), "natural frequency [rad/s]"),)

        def configure(self, context):            # once, before tick 0
            self.context = context
        def reset(self, phase):                  # at tick 0 and at every phase switch
            ...
        def update(self, tick, t, dt, phase, state, reference):
            ...                                  # -> (12,) command

`update` returns, for the 12 joints theta2..theta13 (model/names.py JOINT_NAMES), either the command
accelerations u [rad/s^2] (acceleration interface: the computed-torque stage turns them into torques;
in double support u must satisfy the loop closure Phi u = -gamma, the contract monitor checks it) or
the joint torques T [N m] (effort interface: applied as they are, the computed-torque stage is
bypassed). Joints the phase's chain does not use (ControlContext.active) are ignored.

The ControlContext (control/context.py) holds what a law may read: the body parameters, joint names,
tick period, its own parameter values, and for the current tick the key points, their velocities,
Jacobians and J-dot q-dot, the mass matrix and bias torques, gravity torques, the loop-closure
Jacobian and drift term in double support, and the foot geometry, each computed on first request.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np

from ..config import ConfigError

ACCELERATION = "acceleration"
EFFORT = "effort"
COMMAND_INTERFACES = (ACCELERATION, EFFORT)


@dataclass(frozen=True)
class Parameter:
    """A declared parameter of a law: `<law>.<key>` on the command line (`key:=value`) and in the
    walker config file (a `<law>:` section); validated before anything starts.

    type: float, int, bool, str or list (a list of numbers, as long as its default);
    range: (low, high), inclusive, either end None for unbounded (numbers and list entries);
    choices: the allowed values of a str."""

    key: str
    type: type
    default: Any
    range: tuple | None = None
    choices: tuple | None = None
    description: str = ""

    def expected(self) -> str:
        """What a value must be, as the error messages say it."""
        if self.type is bool:
            return "true or false"
        if self.type is str:
            return "one of " + ", ".join(self.choices) if self.choices else "a string"
        what = {int: "a whole number", float: "a number"}.get(self.type)
        if self.type is list:
            what = f"a list of {len(self.default)} numbers"
        lo, hi = self.range or (None, None)
        if lo is not None and hi is not None:
            return f"{what} in [{lo:g}, {hi:g}]"
        if lo is not None:
            return f"{what} >= {lo:g}"
        if hi is not None:
            return f"{what} <= {hi:g}"
        return what

    def check(self, value, label: str | None = None):
        """The value normalised to the declared type, or ConfigError naming `label` (default the key)."""
        label = label or self.key

        def fail():
            raise ConfigError(f"{label} = {value!r}: expected {self.expected()}")

        def number(v, whole: bool):
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                fail()
            if whole and int(v) != v:
                fail()
            lo, hi = self.range or (None, None)
            if (lo is not None and v < lo) or (hi is not None and v > hi):
                fail()
            return int(v) if whole else float(v)

        if self.type is bool:
            if not isinstance(value, bool):
                fail()
            return value
        if self.type is str:
            if not isinstance(value, str) or (self.choices and value not in self.choices):
                fail()
            return value
        if self.type is list:
            if not isinstance(value, (list, tuple)) or len(value) != len(self.default):
                fail()
            return [number(v, False) for v in value]
        if self.type in (int, float):
            return number(value, self.type is int)
        raise ConfigError(f"{label}: declared with type {self.type!r}; expected float, int, bool, str or list")


class ControlState(NamedTuple):
    """The measured state of tick k: joint angles q [rad] and rates qd [rad/s] (12,), the key points
    (6, 3) [m] and their velocities (6, 3) [m/s] in model/names.py KEY_POINTS order (O1, G1, A10, A11,
    O12, O13). point_velocities may be None (ControlContext.velocity computes them)."""

    q: np.ndarray
    qd: np.ndarray
    points: np.ndarray
    point_velocities: np.ndarray | None = None


class ControlLaw:
    """Base class of a control law (a law need not subclass it, but must have these members)."""

    name: str = ""
    command_interface: str = ACCELERATION
    parameters: tuple = ()

    def configure(self, context) -> None:
        """Called once before tick 0 with the run's ControlContext (keep it: the same object is
        brought up to date before every update). Raise ValueError for a configuration it cannot run."""
        self.context = context

    def reset(self, phase: int) -> None:
        """Called before the first update and before the first update of every new phase (phase id
        0..3: LDS, LSS, RDS, RSS); forget what belongs to the previous phase."""

    def update(self, tick: int, t: float, dt: float, phase: int, state: ControlState, reference) -> np.ndarray:
        """The command of tick k at sim time t [s]; dt [s] is the tick period (simulation.dt);
        reference a gait.reference.Reference (p_des, v_des of the controlled outputs at t + reference.dt,
        labels). Returns 12 accelerations [rad/s^2] or torques [N m] (command_interface)."""
        raise NotImplementedError


def declared(target) -> dict:
    """{key: Parameter} a law class declares."""
    return {p.key: p for p in getattr(target, "parameters", ()) or ()}


def law_values(target, given: dict | None = None, label: str | None = None) -> dict:
    """The law's parameter values: its defaults, updated by `given` ({key: value}), each checked."""
    name = label or getattr(target, "name", "") or "law"
    params = declared(target)
    given = dict(given or {})
    for key in given:
        if key not in params:
            known = ", ".join(sorted(params)) or "none"
            raise ConfigError(f"{name}.{key} = {given[key]!r}: unknown parameter of law {name} "
                              f"(its parameters: {known})")
    return {key: p.check(given.get(key, p.default), f"{name}.{key}") for key, p in params.items()}
