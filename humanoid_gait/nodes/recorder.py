"""recorder node: every data topic of the run, as serialized CDR, into one MCAP file.

Subscriptions are raw (the bytes are stored as they came, no re-encoding, without the run's MAC
trailer; a message without a valid one is not recorded, see humanoid_gait.nodes.auth). Log and publish time of
each message are its sim-time stamp (humanoid_gait.bag.cdr.stamp_reader: the tick in an array's padding, the
first marker's stamp of a MarkerArray, else the leading builtin_interfaces/Time). With record_viz it
also records the visualizer's /viz/walker and /viz/tracking. When the run ends (every stage node, and
the visualizer when recorded, has reported what it published), the recorder waits until it holds as
many messages per topic as were published (or until drain_timeout), finalises the file and reports
what it recorded. SIGINT/SIGTERM also finalise it. The visualizer's report is waited for at most
2 x drain_timeout (an observer never holds up the end). The recorder reports the wall pauses it had
(`paused_s`: stopped, starved; beyond the DDS lease bringup fails the run), and a bag it cannot write
(a full disk) stays `<bag>.part` with a "resource" fault (`write_error` in its report).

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
PAUSE_PROBE_PERIOD = 0.25  # wall s between the checks that this process runs at all
PAUSE_NOTED = 2.0          # wall s without running that the report lists (a pause, SIGSTOP, starvation)
DDS_LEASE_S = 10.0         # participant leaseDuration of nodes/fastdds_fast_discovery.xml
OBSERVERS = (c.VISUALIZER,)  # publishers the drain waits for only a bounded time (they never steer the loop)
OBSERVER_GONE_S = 3.0      # wall s an observer's topics must have no publisher before it counts as gone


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
        self.drain_timeout = float(self.param("drain_timeout"))
        # the bag's channels carry the resolved names (namespace, remaps); the metadata maps them back
        self.resolved = {name: self.resolve_topic_name(c.ros_name(name)) for name in topics}
        for name in topics:
            topic = c.TOPIC[name]
            self.bag.add_topic(self.resolved[name], topic.type_name, qos_yaml(c.qos_profile(topic.qos)))
            self.add_input(topic, self._writer_for(topic), raw=True)
        self._write_config_metadata()
        self.reports: dict[str, dict] = {}
        self.expected: Counter | None = None
        self._drain_timer = None
        self._drain_deadline = 0.0
        self._observer_deadline = None     # until when the drain waits for an observer's report
        self._observer_gone_since = None   # since when no observer topic has had a publisher
        self.write_error = ""              # why the bag cannot be written any more (a full disk)
        self.pauses: list[float] = []      # wall s this process did not run, the longer ones
        self._last_probe = time.monotonic()
        self.create_timer(PAUSE_PROBE_PERIOD, self._probe_pause, clock=wall_clock())
        self.add_control_input(c.REPORT, self._on_report)
        self.start_link_check()

    def _probe_pause(self) -> None:
        """A gap between two runs of this timer is time the recorder did not run (stopped, starved):
        beyond the DDS lease the publishers drop it as a reader, and what they publish meanwhile is lost."""
        now = time.monotonic()
        gap = now - self._last_probe
        self._last_probe = now
        if gap >= PAUSE_NOTED:
            self.pauses.append(round(gap, 3))
            beyond = f", beyond the {DDS_LEASE_S:g} s DDS lease: messages are lost" if gap > DDS_LEASE_S else ""
            self.get_logger().warning(f"did not run for {gap:.1f} s{beyond}")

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
            "namespace": self.get_namespace(),
            # {topic of the table: the name it was recorded under}, where they differ
            "topic_names": json.dumps({n: r for n, r in self.resolved.items() if n != r}),
        })

    def _writer_for(self, topic: c.Topic):
        """Callback storing one raw message at its sim time (humanoid_gait.bag.cdr.stamp_reader:
        the tick in an array's padding, the first marker's stamp of a MarkerArray, else the leading
        builtin_interfaces/Time of header.stamp or Clock.clock). A message without a stamp (an empty
        MarkerArray) or with one MCAP cannot hold (negative: a foreign message of tick -1) is logged at
        the topic's previous stamp."""
        write = self.bag.writer_for(self.resolved[topic.name])
        stamp_of = stamp_reader(topic.type_name, self.tick_clock.period_ns)
        last = [0]
        next_stamp = [0]

        def on_message(data: bytes) -> None:
            if self.bag.closed:
                return                  # the disk is full (or the bag finalised): nothing more goes in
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
            try:
                write(data, stamp)
            except OSError as error:
                self._write_failed(error)
        return on_message

    def _write_failed(self, error: OSError) -> None:
        """The bag cannot be written (ENOSPC, EIO...): keep the partial file as it is, stop recording,
        and ask bringup to stop the run at the next tick boundary (fault "resource")."""
        if self.write_error:
            return
        why = error.strerror or str(error)
        self.write_error = f"cannot write the bag {self.bag.part_path}: {why[:1].lower()}{why[1:]}"
        self.bag.abandon()
        self.get_logger().error(self.write_error)
        self.publish_fault("resource", message=self.write_error)

    def _on_report(self, body: dict) -> None:
        if body.get("node") in self.reporters and isinstance(body.get("published"), dict):
            self.reports[body["node"]] = body
        self._maybe_drain()

    def _observers_settled(self) -> bool:
        """Whether the drain may start without the observers that have not reported: every other
        reporter is in, and each such observer has been gone from the graph for OBSERVER_GONE_S (a
        running participant dropped after a lease expiry is found again well within that) or had
        2 x drain_timeout (its own drain takes up to one)."""
        waiting = [n for n in OBSERVERS if n in self.reporters and n not in self.reports]
        if not waiting:
            return True
        now = time.monotonic()
        if self._observer_deadline is None:
            self._observer_deadline = now + 2 * self.drain_timeout
            self._drain_timer = self.create_timer(DRAIN_POLL_PERIOD, self._maybe_drain, clock=wall_clock())
        if any(self.count_publishers(c.ros_name(t.name)) for t in T.VIZ_TOPICS):
            self._observer_gone_since = None
        elif self._observer_gone_since is None:
            self._observer_gone_since = now
        gone = self._observer_gone_since is not None and now - self._observer_gone_since >= OBSERVER_GONE_S
        if gone or now >= self._observer_deadline:
            self.get_logger().warning(f"no report from {', '.join(waiting)}: finalising without "
                                      f"{'it' if len(waiting) == 1 else 'them'}")
            self.reporters -= set(waiting)
            return True
        return False

    def on_abort(self, body: dict) -> None:
        """faults: bringup ended the run; a dead or hung node ("lost") will not report, so drain to
        what the others report."""
        self.reporters -= set(body.get("lost", []))
        self._maybe_drain()

    def _maybe_drain(self) -> None:
        if self.expected is not None or not set(self.reporters) - set(OBSERVERS) <= set(self.reports):
            return
        if not self._observers_settled():
            return
        if self._drain_timer is not None:
            self.destroy_timer(self._drain_timer)
        self.expected = Counter()
        for name, body in self.reports.items():
            if name in self.reporters:
                self.expected.update({t: n for t, n in body["published"].items() if t in self.bag.counts})
        self._drain_deadline = time.monotonic() + self.drain_timeout
        self._drain_timer = self.create_timer(DRAIN_POLL_PERIOD, self._drain, clock=wall_clock())
        self._drain()

    def missing(self) -> dict[str, int]:
        return {t: n - self.bag.counts[t] for t, n in (self.expected or {}).items() if self.bag.counts[t] < n}

    def _drain(self) -> None:
        if self.reported:
            return
        missing = self.missing()
        if missing and not self.write_error and time.monotonic() < self._drain_deadline:
            return
        self.destroy_timer(self._drain_timer)
        path = self._finalise()
        done = {"recorded": dict(self.bag.counts), "missing": missing, "compression": self.bag.compression.name,
                "paused_s": self.pauses, "lease_s": DDS_LEASE_S}
        if self.write_error:              # the partial file stays <bag>.part: it holds every chunk written
            self.report(bag=None, bag_part=str(self.bag.part_path), write_error=self.write_error, **done)
            return
        self.report(bag=str(path), bag_bytes=path.stat().st_size, **done)
        self.get_logger().info(f"bag finalised: {path} ({sum(self.bag.counts.values())} messages)")

    def _finalise(self) -> Path | None:
        """The run's metadata, the summary and the index, the file moved into place; None (and
        write_error set) when the disk refuses."""
        if self.bag.closed:
            return None if self.write_error else self.bag.path
        try:
            self._write_run_metadata()
            return self.bag.close()
        except OSError as error:
            self._write_failed(error)
            return None

    def _write_run_metadata(self) -> None:
        run = {name: self.reports[name] for name in (c.PLANT, c.CONTROLLER) if name in self.reports}
        self.bag.add_metadata(RUN_METADATA_NAME, {name: json.dumps(body) for name, body in run.items()})

    def close(self) -> None:
        if not self.bag.closed:
            path = self._finalise()
            if path is not None:
                self.get_logger().info(f"bag finalised on shutdown: {path}")


def main(argv=None) -> int:
    return run_node(RecorderNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
