"""A one-line progress report on stderr (tqdm is not a dependency)."""
from __future__ import annotations

import sys
import time

from ..model.phases import PHASES


class ProgressLine:
    """Callable progress(done, total): rewrites one stderr line, at most every `min_interval` s.

    `for_simulation(duration)` adapts it to Simulation.run's progress(t, phase, completed).
    """

    def __init__(self, label: str = "", stream=None, min_interval: float = 0.2):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.min_interval = float(min_interval)
        self._last = -float("inf")
        self._t0 = time.perf_counter()

    def __call__(self, done, total=None) -> None:
        now = time.perf_counter()
        final = total is not None and done >= total
        if not final and now - self._last < self.min_interval:
            return
        self._last = now
        elapsed = now - self._t0
        if total:
            frac = min(max(done / total, 0.0), 1.0)
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            text = f"\r{self.label} [{bar}] {done}/{total} {elapsed:5.1f} s"
        else:
            text = f"\r{self.label} {done} {elapsed:5.1f} s"
        self.stream.write(text + ("\n" if final else ""))
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()

    def for_simulation(self, duration: float | None = None):
        """progress(t, phase, completed) for Simulation.run; shows simulated seconds."""
        def report(t, phase, completed):
            now = time.perf_counter()
            if now - self._last < self.min_interval:
                return
            self._last = now
            tail = f"/{duration:.2f}" if duration else ""
            self.stream.write(f"\r{self.label} t = {t:6.2f}{tail} s  {PHASES[int(phase)]}  "
                              f"cycles {completed}  {now - self._t0:5.1f} s wall")
            self.stream.flush()
        return report
