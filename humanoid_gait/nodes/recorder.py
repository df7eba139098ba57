"""recorder node: every data topic of the run, as serialized CDR, into one MCAP file.

Subscriptions are raw (the bytes are stored as they came, no re-encoding). Log and publish time of
each message are its sim-time stamp. When the run ends (every stage node has reported what it
published), the recorder waits until it holds as many messages per topic as were published (or until
drain_timeout), finalises the file and reports what it recorded. SIGINT/SIGTERM also finalise it.
"""
from __future__ import annotations

import json
import sys
import time
from collections import Counter
from pathlib import Path

from humanoid_gait.bag import cdr
from humanoid_gait.bag.schema import ros_type_name
from humanoid_gait.bag.writer import RawMcapWriter

from . import contract as c
from .base import GraphNode, run_node, wall_clock

DRAIN_POLL_PERIOD = 0.02   # s


def qos_yaml(qos) -> str:
    """rosbag2's offered_qos_profiles channel metadata (the publishers' QoS, rosbag2's layout)."""
    infinite = "\n    sec: 9223372036\n    nsec: 854775807"
    return (f"- history: {int(qos.history)}\n  depth: {qos.depth}\n  reliability: {int(qos.reliability)}\n"
            f"  durability: {int(qos.durability)}\n  deadline:{infinite}\n  lifespan:{infinite}\n"
            f"  liveliness: {int(qos.liveliness)}\n  liveliness_lease_duration:{infinite}\n"
            f"  avoid_ros_namespace_conventions: false\n")


class RecorderNode(GraphNode):
    def __init__(self, parameters=None, topics=c.DATA_TOPICS):
        super().__init__(c.RECORDER, parameters)
        bag_path = self.param("bag_path") or f"bags/run-{time.strftime('%Y%m%d-%H%M%S')}.mcap"
        self.bag = RawMcapWriter(Path(bag_path))
        self.drain_timeout = float(self.param("drain_timeout"))
        for name in topics:
            topic = c.TOPIC[name]
            self.bag.add_topic(name, ros_type_name(topic.msg_type), qos_yaml(c.DATA_QOS))
            self.add_input(topic, self._writer_for(topic), raw=True)
        self.reports: dict[str, dict] = {}
        self.expected: Counter | None = None
        self._drain_timer = None
        self._drain_deadline = 0.0
        self.create_subscription(c.CONTROL_TYPE, c.REPORT, self._on_report, c.LATCHED_QOS)
        self.start_link_check()

    def _writer_for(self, topic: c.Topic):
        """Callback storing one raw message at its sim time: the tick in an array's padding, else the
        leading builtin_interfaces/Time (header.stamp, Clock.clock)."""
        write, name, period_ns = self.bag.write, topic.name, self.tick_clock.period_ns
        if topic.msg_type is c.F64:
            def on_message(data: bytes) -> None:
                write(name, data, int(cdr.multiarray_padding(data, 1)[0]) * period_ns)
        else:
            def on_message(data: bytes) -> None:
                write(name, data, cdr.leading_time_ns(data))
        return on_message

    def _on_report(self, msg) -> None:
        body = json.loads(msg.data)
        if body.get("node") in c.STAGE_NODES:
            self.reports[body["node"]] = body
        if self.expected is None and set(self.reports) == set(c.STAGE_NODES):
            self.expected = Counter()
            for body in self.reports.values():
                self.expected.update({t: n for t, n in body["published"].items() if t in self.bag.counts})
            self._drain_deadline = time.monotonic() + self.drain_timeout
            self._drain_timer = self.create_timer(DRAIN_POLL_PERIOD, self._drain, clock=wall_clock())
            self._drain()

    def missing(self) -> dict[str, int]:
        return {t: n - self.bag.counts[t] for t, n in (self.expected or {}).items() if self.bag.counts[t] < n}

    def _drain(self) -> None:
        if self.bag.closed:
            return
        missing = self.missing()
        if missing and time.monotonic() < self._drain_deadline:
            return
        self.destroy_timer(self._drain_timer)
        path = self.bag.close()
        self.report(bag=str(path), bag_bytes=path.stat().st_size, recorded=dict(self.bag.counts),
                    missing=missing, compression=self.bag.compression.name)
        self.get_logger().info(f"bag finalised: {path} ({sum(self.bag.counts.values())} messages)")

    def close(self) -> None:
        if not self.bag.closed:
            path = self.bag.close()
            self.get_logger().info(f"bag finalised on shutdown: {path}")


def main(argv=None) -> int:
    return run_node(RecorderNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
