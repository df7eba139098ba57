"""recorder node: every data topic of the run, as serialized CDR, into one MCAP file.

Subscriptions are raw (the bytes are stored as they came, no re-encoding, without the run's MAC
trailer; a message without a valid one is not recorded, see humanoid_gait.nodes.auth). Log and publish time of
each message are its sim-time stamp (humanoid_gait.bag.cdr.stamp_reader: the tick in an array's padding, the
first marker's stamp of a MarkerArray, else the leading builtin_interfaces/Time). With record_viz it
also records the visualizer's /viz/walker and /viz/tracking. When the run ends (every stage node, and
the visualizer when recorded, has reported what it published), the recorder waits until it holds as
many messages per topic as were published (or until drain_timeout), finalises the file and reports
what it recorded. SIGINT/SIGTERM also finalise it.

Metadata. The bag carries MCAP metadata records: "humanoid_gait" (written at start: `config` = YAML of
the resolved core config, `controller` = the registry spec, `tick_period` (= simulation.dt), `walker_config`,
`overrides` as JSON) and "humanoid_gait.run" (written when the run ends: the plant's and the
controller's reports as JSON), read back by humanoid_gait.bag.rows.
"""
from __future__ import annotations

import json
import sys
import time
from collections import Counter
from pathlib import Path

import yaml

from .. import topics as T
from ..bag.cdr import stamp_reader
from ..bag.writer import METADATA_NAME, RUN_METADATA_NAME, RawMcapWriter
from . import contract as c
from .auth import AuthError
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
    def __init__(self, parameters=None, topics=None):
        super().__init__(c.RECORDER, parameters)
        self.record_viz = bool(self.param("record_viz"))
        if topics is None:
            topics = [t.name for t in T.TOPICS + (T.VIZ_TOPICS if self.record_viz else ())]
        # whose reports the drain waits for: the publishers of the recorded topics
        self.reporters = {c.TOPIC[name].publisher for name in topics} | set(c.STAGE_NODES)
        bag_path = self.param("bag_path") or f"bags/run-{time.strftime('%Y%m%d-%H%M%S')}.mcap"
        self.bag = RawMcapWriter(Path(bag_path))
        self._write_config_metadata()
        self.drain_timeout = float(self.param("drain_timeout"))
        for name in topics:
            topic = c.TOPIC[name]
            self.bag.add_topic(name, topic.type_name, qos_yaml(c.qos_profile(topic.qos)))
            self.add_input(topic, self._writer_for(topic), raw=True)
        self.reports: dict[str, dict] = {}
        self.expected: Counter | None = None
        self._drain_timer = None
        self._drain_deadline = 0.0
        self.add_control_input(c.REPORT, self._on_report)
        self.start_link_check()

    def _write_config_metadata(self) -> None:
        """The resolved core config (and the controller spec) as the bag's "humanoid_gait" metadata, so
        an analysis of the bag needs nothing else. A config error is left to the stages to report."""
        try:
            cfg = self.core_config()
        except Exception as error:
            self.get_logger().warning(f"no config metadata in the bag: {error}")
            return
        spec = str(self.param("controller") or cfg.get("simulation", {}).get("controller", ""))
        self.bag.add_metadata(METADATA_NAME, {
            "format": "1",
            "config": yaml.safe_dump(cfg, sort_keys=False),
            "controller": spec,
            "tick_period": repr(self.tick_clock.period_ns / c.NS_PER_S),     # = simulation.dt
            "walker_config": str(self.param("walker_config")),
            "overrides": json.dumps(self.core_overrides(), default=str),
        })

    def _writer_for(self, topic: c.Topic):
        """Callback storing one raw message at its sim time (humanoid_gait.bag.cdr.stamp_reader:
        the tick in an array's padding, the first marker's stamp of a MarkerArray, else the leading
        builtin_interfaces/Time of header.stamp or Clock.clock). A message without a stamp (an empty
        MarkerArray) or with one MCAP cannot hold (negative: a foreign message of tick -1) is logged at
        the topic's previous stamp."""
        write = self.bag.writer_for(topic.name)
        stamp_of = stamp_reader(topic.type_name, self.tick_clock.period_ns)
        last = [0]
        next_stamp = [0]

        def on_message(data: bytes) -> None:
            stamp = stamp_of(data)
            if not topic.signed:
                # /clock carries no MAC (its bytes are the stamp alone): only the next tick's is
                # recorded, so a foreign one can at most be a copy of the plant's
                if stamp != next_stamp[0]:
                    self.ignored.add(topic.name, AuthError(f"stamp {stamp} ns out of sequence"))
                    return
                next_stamp[0] += self.tick_clock.period_ns
            if stamp is None or not 0 <= stamp < 1 << 63:     # no stamp, or one MCAP cannot hold
                stamp = last[0]
            last[0] = stamp
            write(data, stamp)
        return on_message

    def _on_report(self, body: dict) -> None:
        if body.get("node") in self.reporters and isinstance(body.get("published"), dict):
            self.reports[body["node"]] = body
        self._maybe_drain()

    def on_abort(self, body: dict) -> None:
        """faults: bringup ended the run; a dead or hung node ("lost") will not report, so drain to
        what the others report."""
        self.reporters -= set(body.get("lost", []))
        self._maybe_drain()

    def _maybe_drain(self) -> None:
        if self.expected is None and self.reporters <= set(self.reports):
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
        self._write_run_metadata()
        path = self.bag.close()
        self.report(bag=str(path), bag_bytes=path.stat().st_size, recorded=dict(self.bag.counts),
                    missing=missing, compression=self.bag.compression.name)
        self.get_logger().info(f"bag finalised: {path} ({sum(self.bag.counts.values())} messages)")

    def _write_run_metadata(self) -> None:
        run = {name: self.reports[name] for name in (c.PLANT, c.CONTROLLER) if name in self.reports}
        self.bag.add_metadata(RUN_METADATA_NAME, {name: json.dumps(body) for name, body in run.items()})

    def close(self) -> None:
        if not self.bag.closed:
            self._write_run_metadata()
            path = self.bag.close()
            self.get_logger().info(f"bag finalised on shutdown: {path}")


def main(argv=None) -> int:
    return run_node(RecorderNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
