"""The tick watchdog of one node: a stall (no input of the tick being collected for tick_timeout wall
seconds) is published as a "stalled" fault on /humanoid_gait/fault (humanoid_gait.nodes.faults)."""
from __future__ import annotations

import time
from typing import Protocol

from . import contract as c
from .process import wall_clock

WATCH_PERIOD_MAX = 0.25           # wall s between the watchdog's checks (at most a quarter of the timeout)


class WatchedNode(Protocol):
    """What the watchdog asks of its node."""
    reported: bool

    def waiting_tick(self) -> int: ...
    def missing_inputs(self) -> list[str]: ...
    def publish_fault(self, kind: str, **body) -> None: ...


class TickWatchdog:
    """After `timeout` wall s without an input of the tick being collected, publish a "stalled" fault
    naming the missing inputs and their publishers; "resumed" if the input comes after all."""

    def __init__(self, node, timeout: float):
        self.node = node
        self.timeout = timeout
        self._timer = None
        self._last_progress = 0.0
        self._stalled = False

    def start(self) -> None:
        self._last_progress = time.monotonic()
        if self._timer is None:
            self._timer = self.node.create_timer(min(WATCH_PERIOD_MAX, self.timeout / 4), self._check,
                                                 clock=wall_clock())

    def stop(self) -> None:
        if self._timer is not None:
            self.node.destroy_timer(self._timer)
            self._timer = None

    def progress(self) -> None:
        """An input of the current tick arrived (or a tick started): the wait starts over."""
        if self._timer is None:
            self.start()
        self._last_progress = time.monotonic()
        if self._stalled:
            self._stalled = False
            self.node.publish_fault("resumed")
            self.node.get_logger().warning("input arrived after all: resumed")

    def _check(self) -> None:
        node: WatchedNode = self.node
        waited = time.monotonic() - self._last_progress
        if self._stalled or node.reported or waited <= self.timeout:
            return
        missing = node.missing_inputs()
        if not missing:
            return
        self._stalled = True
        publishers = sorted({c.TOPIC[t].publisher for t in missing if t in c.TOPIC})
        self.node.get_logger().error(f"no {', '.join(missing)} for tick {node.waiting_tick()} within "
                                     f"{self.timeout:g} s (from {', '.join(publishers)})")
        node.publish_fault("stalled", waiting_for=missing, publishers=publishers, waited_s=round(waited, 3))
