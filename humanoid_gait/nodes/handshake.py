"""The start and end handshake of one node: its links (every publisher matched by its subscribers,
every subscription by its publisher) are polled until all are matched, then the node announces itself
on the latched /humanoid_gait/ready; at the end it publishes its report on /humanoid_gait/report (both
signed with the run key: node.publish_control)."""
from __future__ import annotations

import os
from typing import Callable

from . import contract as c
from .process import wall_clock

LINK_POLL_PERIOD = 0.02           # s of wall time between link-matching checks before tick 0


class Handshake:
    def __init__(self, node, on_ready: Callable[[], None]):
        self.node = node
        self.on_ready = on_ready
        self.links: list[tuple[str, Callable[[], bool]]] = []     # (label, is it matched?)
        self._ready_pub = node.create_publisher(c.CONTROL_TYPE, c.READY, c.LATCHED_QOS)
        self._report_pub = node.create_publisher(c.CONTROL_TYPE, c.REPORT, c.LATCHED_QOS)
        self._timer = None

    def add_link(self, label: str, matched: Callable[[], bool]) -> None:
        self.links.append((label, matched))

    def missing(self) -> list[str]:
        return [label for label, matched in self.links if not matched()]

    def start(self) -> None:
        """Poll until every link is matched, then announce ready and call on_ready."""
        self._timer = self.node.create_timer(LINK_POLL_PERIOD, self._check, clock=wall_clock())
        self._check()

    def _check(self) -> None:
        if self._timer is None or self.missing():
            return
        self.node.destroy_timer(self._timer)
        self._timer = None
        self.node.publish_control(self._ready_pub, c.READY, {"node": self.node.get_name(), "pid": os.getpid()})
        self.on_ready()

    def publish_report(self, body: dict) -> None:
        self.node.publish_control(self._report_pub, c.REPORT, body)
