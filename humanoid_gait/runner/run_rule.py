"""When a run ends: the one tick/stop rule of the in-process runner (humanoid_gait.sim) and the plant
node (humanoid_gait.nodes.plant).

Before tick k (plant time t_k): the run ends at `duration` (t_k >= duration), has stalled when it
ends by cycles and t_k passes the stall limit (4 s per wanted cycle + 2 s unless given), and ends
at `max_ticks` (k >= max_ticks). After the phase of tick k is selected: a gait cycle is complete
when the start phase comes round again; with `cycles` wanted (and no duration) the run ends there,
before tick k is stepped, so tick k is not part of the run.
"""
from __future__ import annotations

from dataclasses import dataclass

STALL_SECONDS_PER_CYCLE = 4.0
STALL_MARGIN = 2.0


@dataclass
class RunRule:
    """Counts the gait cycles of one run and says when it ends. None (or 0) = no such limit."""

    start_phase: int
    cycles: int | None = None         # end after this many completed gait cycles
    duration: float | None = None     # end at this plant time [s] (cycles are then only counted)
    max_ticks: int | None = None      # end before this tick
    stall_after: float | None = None  # [s] of plant time; default: see the module docstring

    def __post_init__(self):
        self.cycles = int(self.cycles) if self.cycles else None
        self.duration = float(self.duration) if self.duration else None
        self.max_ticks = int(self.max_ticks) if self.max_ticks else None
        if self.stall_after is None and self.ends_by_cycles:
            self.stall_after = STALL_SECONDS_PER_CYCLE * self.cycles + STALL_MARGIN
        self.previous_phase = int(self.start_phase)
        self.completed = 0

    @property
    def ends_by_cycles(self) -> bool:
        return self.cycles is not None and self.duration is None

    @property
    def unbounded(self) -> bool:
        """Nothing but a stop request from outside ends the run."""
        return not (self.ends_by_cycles or self.duration or self.max_ticks or self.stall_after)

    def before_tick(self, t: float, tick: int) -> tuple[str, str]:
        """("", "") to run tick `tick` at plant time t, else (kind, reason) of the end:
        kind "duration", "stalled" or "max_ticks"."""
        if self.duration is not None and t >= self.duration - 1e-9:
            return "duration", f"{self.duration} s"
        if self.stall_after is not None and t > self.stall_after:
            return "stalled", (f"stalled: {self.cycles} gait cycles not completed within "
                               f"{self.stall_after:.1f} s")
        if self.max_ticks is not None and tick >= self.max_ticks:
            return "max_ticks", f"{self.max_ticks} ticks"
        return "", ""

    def phase_selected(self, phase: int) -> bool:
        """Count a completed cycle at `phase` (the phase of the current tick); True when the run
        ends here, before the tick is stepped."""
        phase = int(phase)
        if phase == self.start_phase and self.previous_phase != self.start_phase:
            self.completed += 1
            if self.ends_by_cycles and self.completed >= self.cycles:
                return True
        self.previous_phase = phase
        return False

    @property
    def cycles_reason(self) -> str:
        return f"{self.completed} gait cycles"
