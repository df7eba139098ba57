"""Errors of the core. Every message names what was wrong; run-stopping failures carry the
tick and phase at which they happened."""
from __future__ import annotations

import numpy as np


class GaitError(RuntimeError):
    """Base class: the run cannot go on."""


class NumericalFailure(GaitError):
    """A singular or ill-conditioned system, a diverging state, or an open loop."""

    def __init__(self, reason: str, tick: int | None = None, phase: str | None = None):
        self.reason, self.tick, self.phase = reason, tick, phase
        where = []
        if tick is not None:
            where.append(f"tick {tick}")
        if phase is not None:
            where.append(phase)
        super().__init__(f"{', '.join(where)}: {reason}" if where else reason)


class ContactViolation(GaitError):
    """A foot's contact with the ground cannot hold the wrench the motion needs (contact.check: fail)."""

    def __init__(self, tick: int, phase: str, side: str, condition: str, detail: str):
        self.tick, self.phase, self.side, self.condition = tick, phase, side, condition
        super().__init__(f"tick {tick}, {phase}: {side} foot contact violated ({condition}): {detail}")


class StartPostureError(GaitError, ValueError):
    """The configured starting posture cannot be reached (or only with a stretched knee)."""


def check_vector(name: str, value, size: int = 12):
    """A finite float vector of `size` entries, or ValueError naming the problem."""
    v = np.asarray(value, dtype=float)
    if v.shape != (size,):
        raise ValueError(f"{name}: expected {size} values, got shape {v.shape}")
    bad = ~np.isfinite(v)
    if bad.any():
        raise ValueError(f"{name}: non-finite value at index {', '.join(map(str, np.flatnonzero(bad)))}")
    return v


class ContractViolation(GaitError):
    """A control law's command broke the loop's contract (control/contract.py): the realised
    accelerations differ from the commanded ones, or the command violates the loop closure."""

    def __init__(self, law: str, tick: int, phase: str, residual: float, loop_violation: float, tolerance: float):
        self.law, self.tick, self.phase = law, tick, phase
        self.residual, self.loop_violation, self.tolerance = residual, loop_violation, tolerance
        super().__init__(
            f"contract violation by law {law!r} at tick {tick} ({phase}): realised joint accelerations differ "
            f"from the command by {residual:.3g} rad/s^2, loop-closure violation |Phi u + gamma| = "
            f"{loop_violation:.3g} (> simulation.contract_tolerance = {tolerance:g})")
