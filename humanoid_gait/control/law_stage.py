"""The control stage of the loop: one law on the API of control/api.py, driven tick by tick.

    stage = build_law(spec, model, cfg)          # control/registry.py: configure(context) done
    command = stage.step(tick, t, phase, q, qd, points, point_velocities, reference)

`step` brings the context to the tick, calls the law's reset(phase) before its first update and at
every phase switch, then update(tick, t, dt, phase, state, reference), and checks the command (12
finite values). stage.command_interface says what the command is (control/api.py).
"""
from __future__ import annotations

import math

import numpy as np

from ..errors import NumericalFailure
from ..model.phases import PHASES, phase_id
from .api import ACCELERATION, ControlLaw, ControlState


class LegacyLaw(ControlLaw):
    """A law of the earlier interface, command(phase, q, qd, ref, points) -> u, on this API."""

    command_interface = ACCELERATION

    def __init__(self, inner):
        self.inner = inner
        self.name = inner.name

    def update(self, tick, t, dt, phase, state, reference):
        return self.inner.command(phase, state.q, state.qd, reference, state.points)


class LawStage:
    """A configured law and its context, in the loop."""

    def __init__(self, law, context, label: str = ""):
        self.law = law
        self.context = context
        self.label = label or law.name
        self.name = law.name
        self.command_interface = getattr(law, "command_interface", ACCELERATION)
        self._phase = None
        self._calls = 0

    def configure(self, context=None) -> None:
        """The law's configure(context) again (a switch to it mid-run: runner/switching.py); its own
        context unless another is given."""
        self.law.configure(self.context if context is None else context)

    def reset(self, phase) -> None:
        """The law's reset(phase) now (a switch to it), so the tick of the switch does not call it twice."""
        self._phase = phase_id(phase)
        self.law.reset(self._phase)

    def step(self, tick: int, t: float, phase, q, qd, points, point_velocities, reference) -> np.ndarray:
        ph = phase_id(phase)
        state = ControlState(np.asarray(q, float), np.asarray(qd, float), np.asarray(points, float),
                             None if point_velocities is None else np.asarray(point_velocities, float))
        self.context.at(tick, ph, state)
        if ph != self._phase:
            self.law.reset(ph)
            self._phase = ph
        self._calls += 1
        cmd = np.asarray(self.law.update(int(tick), float(t), self.context.dt, ph, state, reference), dtype=float)
        if cmd.shape != (12,):
            raise NumericalFailure(f"law {self.name}: update returned shape {cmd.shape}, expected (12,) "
                                   f"({self.command_interface})", tick, PHASES[ph])
        # the sum is finite when every entry is (up to overflow, which the exact test then clears); a
        # numpy reduction costs more than the list
        if not math.isfinite(sum(cmd.tolist())) and not np.isfinite(cmd).all():
            bad = ", ".join(f"theta{i + 2}" for i in np.flatnonzero(~np.isfinite(cmd)))
            raise NumericalFailure(f"law {self.name}: non-finite {self.command_interface} command on {bad}",
                                   tick, PHASES[ph])
        return cmd

    def command(self, phase, q, qd, ref, points) -> np.ndarray:
        """The earlier call (no tick, time or point velocities): the calls are counted as ticks."""
        tick = self._calls
        return self.step(tick, tick * self.context.dt, phase, q, qd, points, None, ref)
