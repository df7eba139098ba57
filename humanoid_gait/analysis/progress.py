"""A one-line progress report on stderr (tqdm is not a dependency)."""
from __future__ import annotations

import sys
import time

from ..model.phases import PHASES


PLAIN_INTERVAL = 5.0      # [s] between the plain lines written to a stream that is no terminal


def is_terminal(stream) -> bool:
    """Whether `stream` is a terminal (progress rewrites one line there; elsewhere it writes plain lines)."""
    try:
        return bool(stream.isatty())
    except (AttributeError, ValueError):
        return False


class ProgressLine:
    """Callable progress(done, total): rewrites one stderr line, at most every `min_interval` s.
    On a stream that is no terminal (a pipe, a log file) it writes plain lines instead, one every
    PLAIN_INTERVAL s and the final one, never a carriage return.

    `for_simulation(duration)` adapts it to Simulation.run's progress(t, phase, completed).
    """

    def __init__(self, label: str = "", stream=None, min_interval: float = 0.2):
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.terminal = is_terminal(self.stream)
        self.min_interval = float(min_interval) if self.terminal else max(float(min_interval), PLAIN_INTERVAL)
        self._last = time.perf_counter() if not self.terminal else -float("inf")
        self._t0 = time.perf_counter()

    def _write(self, text: str, final: bool) -> None:
        if self.terminal:
            self.stream.write("\r" + text + ("\n" if final else ""))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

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
            text = f"{self.label} [{bar}] {done}/{total} {elapsed:5.1f} s"
        else:
            text = f"{self.label} {done} {elapsed:5.1f} s"
        self._write(text, final)

    def close(self) -> None:
        if self.terminal:              # end the rewritten line; plain lines are ended already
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
            self._write(f"{self.label} t = {t:6.2f}{tail} s  {PHASES[int(phase)]}  "
                        f"cycles {completed}  {now - self._t0:5.1f} s wall", False)
        return report
