"""Switching the control law mid-run, at a tick boundary (ROS-free: the in-process runner and the
controller node share it).

A switch names the tick it takes effect at: `SwitchRequest(tick=k, law="resolved_acceleration")`
makes that law compute tick k and every later one (until the next switch). Every law a run may switch
to is built before tick 0 (`LawSwitcher(laws, initial)`), so a switch never constructs anything in the
loop. When a law becomes active, first its `configure(context)` (when it has one and the switcher was
given a context) and then its `reset(phase)` (or `reset()`) is called with the phase of tick k; then
it computes tick k. The same schedule therefore gives the same commands in-process and in the ROS
graph, whenever the request arrived, as long as it arrived before tick k was computed (a later one is
refused: `SwitchError`).

On the command line: `--switch TICK:LAW` (repeatable), e.g. `--switch 80:resolved_acceleration
--switch 200:opc`; in a config: `simulation.switch: ["80:resolved_acceleration", "200:opc"]`.
"""
from __future__ import annotations

import inspect
from dataclasses import dataclass
from typing import Any, Callable, Iterable

from ..config import ConfigError


class SwitchError(ConfigError):
    """A switch request that cannot be applied (unknown law, malformed, or its tick has passed)."""


@dataclass(frozen=True, order=True)
class SwitchRequest:
    tick: int            # the first tick the law computes
    law: str             # the spec of a law the switcher holds

    def text(self) -> str:
        return f"{self.tick}:{self.law}"


def parse_switch(text: str) -> SwitchRequest:
    """'TICK:LAW' -> SwitchRequest; SwitchError naming the text otherwise. LAW may itself hold a colon
    (a 'package.module:Class' spec)."""
    tick_text, sep, law = str(text).partition(":")
    try:
        tick = int(tick_text)
    except ValueError:
        tick = -1
    if not sep or not law.strip() or tick < 0:
        raise SwitchError(f"switch {text!r}: expected TICK:LAW (a tick >= 0 and a control law, "
                          f"e.g. 80:resolved_acceleration)")
    return SwitchRequest(tick, law.strip())


def parse_schedule(items: Iterable[str] | str | None) -> list[SwitchRequest]:
    """A schedule from 'TICK:LAW' items (or one comma-separated string), in tick order; two switches
    at one tick are a SwitchError."""
    if items is None:
        return []
    if isinstance(items, str):
        items = [s for s in items.split(",") if s.strip()]
    schedule = sorted(parse_switch(s) for s in items)
    for a, b in zip(schedule, schedule[1:]):
        if a.tick == b.tick:
            raise SwitchError(f"switch: two switches at tick {a.tick} ({a.law}, {b.law})")
    return schedule


def schedule_laws(initial: str, schedule: Iterable[SwitchRequest], extra: Iterable[str] = ()) -> list[str]:
    """Every law a run needs built: the initial one, then those of `extra` and the schedule, once each."""
    laws = [initial]
    for spec in [*extra, *(r.law for r in schedule)]:
        if spec and spec not in laws:
            laws.append(spec)
    return laws


def _takes_no_argument(method) -> bool:
    try:
        return all(p.default is not p.empty or p.kind in (p.VAR_POSITIONAL, p.VAR_KEYWORD)
                   for p in inspect.signature(method).parameters.values())
    except (TypeError, ValueError):
        return False


def call_reset(law: Any, phase: int) -> None:
    """law.reset(phase), or law.reset() for a law whose reset takes no phase; nothing without one."""
    reset = getattr(law, "reset", None)
    if not callable(reset):
        return
    try:
        takes_phase = any(p.kind in (p.POSITIONAL_ONLY, p.POSITIONAL_OR_KEYWORD, p.VAR_POSITIONAL)
                          for p in inspect.signature(reset).parameters.values())
    except (TypeError, ValueError):
        takes_phase = True
    reset(phase) if takes_phase else reset()


class LawSwitcher:
    """The laws of a run, built before tick 0, and which one is active.

    laws: {spec: law}, in the order of `names` (index i is what /control/active_law carries);
    initial: the spec active from tick 0; context: a callable (phase) -> context handed to a law's
    configure() when it becomes active (None: configure is not called)."""

    def __init__(self, laws: dict[str, Any], initial: str, schedule: Iterable[SwitchRequest] = (),
                 context: Callable[[int], Any] | None = None):
        if initial not in laws:
            raise SwitchError(f"switch: initial law {initial!r} is not among {list(laws)}")
        self.laws = dict(laws)
        self.names = list(self.laws)
        self.active = initial
        self.context = context
        self.pending: dict[int, str] = {}
        self.history: list[SwitchRequest] = [SwitchRequest(0, initial)]    # what was applied, in order
        self.next_tick = 0              # the tick the next select() is for
        for request in schedule:
            self.request(request)

    @property
    def law(self) -> Any:
        return self.laws[self.active]

    @property
    def index(self) -> int:
        """The active law's index in `names`."""
        return self.names.index(self.active)

    def request(self, request: SwitchRequest) -> None:
        """Schedule a switch; SwitchError for a law not held or a tick already computed."""
        if request.law not in self.laws:
            raise SwitchError(f"switch {request.text()}: law {request.law!r} is not among the laws built "
                              f"for this run ({', '.join(self.names)}; add it to switch_laws)")
        if request.tick < self.next_tick:
            raise SwitchError(f"switch {request.text()}: tick {request.tick} has been computed already "
                              f"(next tick {self.next_tick})")
        self.pending[request.tick] = request.law

    def select(self, tick: int, phase: int) -> Any:
        """The law that computes tick `tick` (in phase `phase`), switched to first if one is due."""
        spec = self.pending.pop(tick, None)
        if spec is not None and spec != self.active:
            law = self.laws[spec]
            configure = getattr(law, "configure", None)
            if callable(configure) and self.context is not None:
                configure(self.context(phase))
            elif callable(configure) and _takes_no_argument(configure):
                configure()                         # a control stage configuring its law with its own context
            call_reset(law, phase)
            self.active = spec
            self.history.append(SwitchRequest(tick, spec))
        self.next_tick = tick + 1
        return self.law

    def command(self, tick: int, phase, q, qd, ref, points):
        """The active law's command of tick `tick` (after the switch due at it)."""
        return self.select(tick, int(phase)).command(phase, q, qd, ref, points)

    def switches(self) -> list[str]:
        """The switches applied ('TICK:LAW', the initial law at tick 0 first)."""
        return [r.text() for r in self.history]
