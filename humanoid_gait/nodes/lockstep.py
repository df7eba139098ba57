"""The lockstep input buffer of a stage: tick k's inputs are handed over once, when all are in."""
from __future__ import annotations

from typing import Any, Iterable


class LockstepError(RuntimeError):
    pass


class TickInputs:
    """Collects the inputs of each tick; hands over tick k exactly once, when all have arrived, in
    increasing tick order. A duplicate, a stale or an out-of-order tick is a LockstepError."""

    def __init__(self, names: Iterable[str], first_tick: int = 0):
        self.names = frozenset(names)
        self.next_tick = first_tick
        self._pending: dict[int, dict[str, Any]] = {}

    def put(self, tick: int, name: str, value: Any) -> dict[str, Any] | None:
        if tick < self.next_tick:
            raise LockstepError(f"{name}: tick {tick} arrived after tick {self.next_tick - 1} was used")
        if tick > self.next_tick:
            # in lockstep no input of tick k + 1 exists before this stage has completed tick k (the
            # plant starts k + 1 only with the torques of k), so this one is out of order: keeping it
            # would make the genuine message of that tick look like a duplicate
            raise LockstepError(f"{name}: tick {tick} arrived while tick {self.next_tick} is being collected")
        slot = self._pending.setdefault(tick, {})
        if name in slot:
            raise LockstepError(f"{name}: tick {tick} received twice")
        slot[name] = value
        if len(slot) < len(self.names):
            return None
        if tick != self.next_tick:
            raise LockstepError(f"tick {tick} complete while tick {self.next_tick} is still missing inputs")
        del self._pending[tick]
        self.next_tick += 1
        return slot
