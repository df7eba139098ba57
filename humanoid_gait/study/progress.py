"""The study's progress on stderr: trials done of all, how many failed, throughput and ETA. On a terminal
one line rewritten in place; otherwise (a log, CI) a plain line every twentieth of the study or 10 s."""
from __future__ import annotations

import sys
import time

from ..analysis.progress import is_terminal


class StudyProgress:
    def __init__(self, total: int, already: int = 0, label: str = "sweep", stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.tty = is_terminal(self.stream)
        self.total, self.done, self.failed = int(total), int(already), 0
        self.session_done = 0
        self.label = label
        self.t0 = time.perf_counter()
        self._last = -float("inf")
        self._last_count = self.done
        self.step = max(1, self.total // 20)

    def update(self, row: dict) -> None:
        self.done += 1
        self.session_done += 1
        if row.get("status") not in ("ok", "pruned"):
            self.failed += 1
        now = time.perf_counter()
        final = self.done >= self.total
        if self.tty:
            if final or now - self._last >= 0.2:
                self._emit("\r" + self.line(now) + ("\n" if final else ""))
        elif final or self.done - self._last_count >= self.step or now - self._last >= 10.0:
            self._emit(self.line(now) + "\n")
            self._last_count = self.done

    def line(self, now: float | None = None) -> str:
        now = time.perf_counter() if now is None else now
        elapsed = now - self.t0
        frac = self.done / self.total if self.total else 1.0
        bar = "#" * int(24 * frac) + "-" * (24 - int(24 * frac))
        rate = self.session_done / elapsed if elapsed > 0 else 0.0
        eta = (self.total - self.done) / rate if rate > 0 else float("nan")
        eta_text = f"{eta:.0f} s" if eta == eta else "?"
        return (f"[{self.label}] [{bar}] {self.done}/{self.total} trials, {self.failed} failed, "
                f"{rate:.2f} trials/s, ETA {eta_text}")

    def _emit(self, text: str) -> None:
        self._last = time.perf_counter()
        self.stream.write(text)
        self.stream.flush()
