"""`humanoid-gait replay BAG`: republish a recorded run on ROS 2 topics with its original timing, like
`ros2 bag play`, so live tools (the visualizer, Foxglove through the live node, rqt, plots) can
subscribe to it.

    humanoid-gait replay BAG [--rate R] [--loop] [--topics T ...] [--live [--live-port P]] ...

One publisher per recorded channel with messages, of the channel's own type (its schema name, e.g.
sensor_msgs/msg/JointState), reliable, volatile, keep-last 1000 (the graph's data QoS). Messages go
out as the raw CDR bytes of the bag (no re-encoding), in log-time order, paced by log time: message
i is sent at wall0 + (log_i - log_0) / rate (rate 0: as fast as possible). The bag's /clock is
republished too (whatever --topics selects; `--no-clock` leaves it out), so nodes with use_sim_time
follow the replayed time. The run's topics go out with a MAC trailer (humanoid_gait.nodes.auth) under
the key of $HUMANOID_GAIT_RUN_KEY / $HUMANOID_GAIT_RUN_KEY_FILE (else one drawn here): a graph node
(the visualizer) started with the same key reads the replay; other tools ignore the trailer. `--loop` starts again at the end (the clock jumps back). `--live` also
serves the bag over the Foxglove WebSocket protocol (humanoid_gait.live.foxglove_server).
`--wait-subscribers N` holds the first message until every publisher has N matched subscriptions
(polled, bounded by --wait-timeout). A progress line goes to stderr. Ctrl-C / SIGTERM stop at the
next message. Every process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless it is set.

The bag is read with humanoid_gait.bag.reader (raw_messages): a damaged file (truncated, e.g. the
`.mcap.part` of a killed recorder, or with a corrupt chunk) is replayed as far as it is readable, with
one line on stderr saying how much was read ("replay: warning: BAG: read 966 of ? messages (t =
0.00-0.62 s): the file ends early ..."); a file that is no bag or holds nothing readable (empty, text,
not MCAP) is one line on stderr and exit code 2.
"""
from __future__ import annotations

import argparse
import importlib
import json
import os
import signal
import sys
import time
from collections import Counter
from pathlib import Path

import rclpy
from mcap.reader import make_reader
from rclpy.duration import Duration
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions

from humanoid_gait.bag.reader import BagError, partial_read, raw_messages
from humanoid_gait.bag.schema import schema_text
from humanoid_gait.config import ConfigError
from humanoid_gait.live.foxglove_server import DEFAULT_HOST, DEFAULT_PORT, FoxgloveLive
from humanoid_gait.nodes import auth
from humanoid_gait.nodes.contract import DATA_QOS, TOPIC
from humanoid_gait.options import OneLineParser, non_negative_number, non_negative_seconds, port_number, whole_number
from humanoid_gait.run_plan import domain_id_arg
from humanoid_gait.supervision import default_domain_id

ACK_TIMEOUT = 5.0           # s for the subscribers to acknowledge the last messages
POLL = 0.02                 # s between subscriber-matching checks


def message_class(type_name: str):
    """The rclpy message class of 'pkg/msg/Type'."""
    parts = type_name.split("/")
    if len(parts) == 2:
        parts = [parts[0], "msg", parts[1]]
    if len(parts) != 3:
        raise ValueError(f"not a message type name: {type_name!r}")
    return getattr(importlib.import_module(f"{parts[0]}.{parts[1]}"), parts[2])


def bag_channels(path: Path) -> tuple[dict[str, str], dict[str, int], tuple[int, int]]:
    """({topic: type name}, {topic: message count}, (first, last) log time ns) from the summary;
    ValueError if the file has none (a damaged file: Replayer reads it with humanoid_gait.bag.reader)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception as error:
        raise ValueError(f"{path}: no readable MCAP summary ({error})") from None
    if summary is None:
        raise ValueError(f"{path}: no MCAP summary (not finalised?)")
    types, counts = {}, {}
    for cid, channel in summary.channels.items():
        schema = summary.schemas.get(channel.schema_id)
        types[channel.topic] = schema.name if schema else ""
        counts[channel.topic] = summary.statistics.channel_message_counts.get(cid, 0) if summary.statistics else 0
    span = (summary.statistics.message_start_time, summary.statistics.message_end_time) if summary.statistics else (0, 0)
    return types, counts, span


def bag_schemas(path: Path) -> dict[str, str]:
    """{topic: schema text} from the summary ({} without one)."""
    try:
        with open(path, "rb") as f:
            summary = make_reader(f).get_summary()
    except Exception:
        return {}
    if summary is None:
        return {}
    out = {}
    for channel in summary.channels.values():
        schema = summary.schemas.get(channel.schema_id)
        out[channel.topic] = schema.data.decode() if schema else ""
    return out


class Replayer:
    def __init__(self, args: argparse.Namespace):
        self.args = args
        self.path = Path(args.bag)
        self.stop_reason = ""
        self.sent: dict[str, int] = {}
        self.live = None
        self.live_url = None
        # every readable message (humanoid_gait.bag.reader: BagError if the file is no bag or holds
        # nothing readable; a damaged one gives what it holds, said in self.damage)
        self.messages, check = raw_messages(self.path)
        try:
            types, stated, _ = bag_channels(self.path)
        except ValueError:
            types, stated = {}, None
        for record in self.messages:
            types.setdefault(record.topic, record.type_name)
        self.damage = "" if check.ok else partial_read(check, None if stated is None else sum(stated.values()))
        self.bag_counts = dict(Counter(r.topic for r in self.messages))
        self.span = (self.messages[0].log_time, self.messages[-1].log_time) if self.messages else (0, 0)
        self.schemas = bag_schemas(self.path)
        wanted = set(args.topics) if args.topics else set(types)
        unknown = wanted - set(types)
        if unknown:                        # a usage mistake: ConfigError, exit 2
            raise ConfigError(f"--topics: not in the bag: {' '.join(sorted(unknown))} "
                              f"(it has {' '.join(sorted(types))})")
        if not args.no_clock and "/clock" in types:
            wanted.add("/clock")
        elif args.no_clock:
            wanted.discard("/clock")
        # one publisher per channel with messages (a channel the run never wrote to, e.g. a toe's joint
        # wrench in a run without that double support, is left out)
        self.types = {t: types[t] for t in sorted(wanted) if self.bag_counts.get(t)}
        self.messages = [r for r in self.messages if r.topic in self.types]

    def schema_of(self, topic: str) -> str:
        """The channel's schema text: the bag's, else generated from the installed message files."""
        if topic not in self.schemas:
            try:
                self.schemas[topic] = schema_text(self.types[topic])
            except Exception:
                self.schemas[topic] = ""
        return self.schemas[topic]

    def on_signal(self, signum, _frame) -> None:
        self.stop_reason = signal.Signals(signum).name

    def say(self, text: str) -> None:
        if not self.args.quiet:
            print(f"[replay] {text}", file=sys.stderr, flush=True)

    def run(self) -> dict:
        signal.signal(signal.SIGINT, self.on_signal)
        signal.signal(signal.SIGTERM, self.on_signal)
        os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        os.environ.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE",
                              str(Path(__file__).resolve().parent / "nodes" / "fastdds_fast_discovery.xml"))
        domain = self.args.domain_id
        rclpy.init(domain_id=domain, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("replay", start_parameter_services=False, enable_rosout=False,
                                 parameter_overrides=[Parameter("start_type_description_service", value=False)])
        self.publishers = {}
        # signed with the key of $HUMANOID_GAIT_RUN_KEY(_FILE), else one of this process, so graph nodes
        # given the same key (the visualizer) take the replay as a run's (docs/security.md)
        key = auth.run_key()
        self.signers = {topic: auth.DataSigner(key, topic) for topic in self.types
                        if topic in TOPIC and TOPIC[topic].signed}
        try:
            for topic, type_name in self.types.items():
                self.publishers[topic] = node.create_publisher(message_class(type_name), topic, DATA_QOS)
                self.sent[topic] = 0
            if self.args.live:
                self.live = FoxgloveLive(port=self.args.live_port, host=self.args.live_host)
                for topic, type_name in self.types.items():      # every channel before any message
                    self.live.channel(topic, type_name, self.schema_of(topic))
                self.live_url = self.live.url
                self.say(f"live: Foxglove WebSocket server on {self.live_url}")
                if self.args.live_wait:
                    self.say("waiting for a Foxglove client to subscribe")
                    while not self.stop_reason and not self.live.wait_for_subscriber(timeout=0.2):
                        pass
            self.say(f"{self.path}: {sum(self.bag_counts.get(t, 0) for t in self.types)} messages on "
                     f"{len(self.types)} topics, {(self.span[1] - self.span[0]) / 1e9:.2f} s, rate {self.args.rate:g}"
                     f" (domain {domain})")
            self._wait_for_subscribers()
            wall0 = time.monotonic()
            first_wall = last_wall = None
            passes = 0
            while not self.stop_reason:
                first, last = self._one_pass()
                first_wall = first if first_wall is None else first_wall
                last_wall = last if last is not None else last_wall
                passes += 1
                if not self.args.loop:
                    break
            self._flush()
            wall = time.monotonic() - wall0
            if self.live is not None:
                self._drain_live()
        finally:
            if self.live is not None:
                self.live.close()
            node.destroy_node()
            rclpy.try_shutdown()
        if not self.args.quiet:
            sys.stderr.write("\n")
        result = {"bag": str(self.path), "rate": self.args.rate, "passes": passes, "published": self.sent,
                  "wall_s": wall, "first_to_last_s": (last_wall - first_wall) if first_wall is not None and last_wall is not None else 0.0,
                  "bag_span_s": (self.span[1] - self.span[0]) / 1e9, "stopped": self.stop_reason,
                  "live_url": self.live_url}
        self.say(f"published {sum(self.sent.values())} messages in {wall:.2f} s"
                 + (f" ({self.stop_reason})" if self.stop_reason else ""))
        return result

    def _drain_live(self) -> None:
        """The Foxglove server sends from queues of its own, and stopping it drops what is still
        queued: keep it up until every subscribed client has gone or --live-linger seconds pass."""
        deadline = time.monotonic() + self.args.live_linger
        while not self.stop_reason and time.monotonic() < deadline and self.live.has_subscribers():
            time.sleep(0.05)

    def _wait_for_subscribers(self) -> None:
        n = self.args.wait_subscribers
        if n <= 0:
            return
        deadline = time.monotonic() + self.args.wait_timeout
        while not self.stop_reason:
            lacking = [t for t, p in self.publishers.items() if p.get_subscription_count() < n]
            if not lacking:
                return
            if time.monotonic() > deadline:
                self.say(f"no {n} subscribers after {self.args.wait_timeout} s on {lacking}; publishing anyway")
                return
            time.sleep(POLL)

    def _one_pass(self) -> tuple[float | None, float | None]:
        """Publish the bag once; (wall time of the first, of the last message)."""
        rate = self.args.rate
        total_span = max(self.span[1] - self.span[0], 1)
        first = last = None
        last_progress = 0.0
        n = 0
        wall0 = log0 = None
        for message in self.messages:
            if self.stop_reason:
                break
            if wall0 is None:
                wall0, log0 = time.monotonic(), message.log_time
            if rate > 0:
                delay = (message.log_time - log0) / 1e9 / rate - (time.monotonic() - wall0)
                if delay > 0:
                    time.sleep(delay)          # pacing to the recorded timeline (not synchronisation)
            topic = message.topic
            signer = self.signers.get(topic)
            self.publishers[topic].publish(signer.sign(message.data) if signer else bytes(message.data))
            if self.live is not None:
                self.live.forward(topic, self.types[topic], self.schema_of(topic), message.data, message.log_time)
            self.sent[topic] += 1
            n += 1
            now = time.monotonic()
            first = now if first is None else first
            last = now
            if not self.args.quiet and now - last_progress >= 0.25:
                last_progress = now
                t = (message.log_time - self.span[0]) / 1e9
                sys.stderr.write(f"\r[replay] t = {t:7.2f} / {total_span / 1e9:.2f} s  "
                                 f"{100.0 * (message.log_time - self.span[0]) / total_span:5.1f} %  {n} messages")
                sys.stderr.flush()
        return first, last

    def _flush(self) -> None:
        """Give reliable subscribers the time to acknowledge what was sent (bounded)."""
        deadline = time.monotonic() + ACK_TIMEOUT
        for pub in self.publishers.values():
            remaining = max(deadline - time.monotonic(), 0.0)
            try:
                pub.wait_for_all_acked(Duration(nanoseconds=int(remaining * 1e9)))
            except Exception:
                pass


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="humanoid-gait replay", description=__doc__.split("\n\n")[0],
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("bag", help="a recorded run (.mcap)")
    p.add_argument("--rate", type=non_negative_number, default=1.0, help="playback speed, x real time (default 1; 0 = flat out)")
    p.add_argument("--loop", action="store_true", help="start again at the end, until Ctrl-C")
    p.add_argument("--topics", nargs="+", default=None, metavar="T", help="only these topics (and /clock)")
    p.add_argument("--no-clock", action="store_true", help="do not republish /clock")
    p.add_argument("--domain-id", type=domain_id_arg, default=None, metavar="ID",
                   help="ROS domain to publish in (default: $ROS_DOMAIN_ID, else 0, as bringup and every ROS 2 tool)")
    p.add_argument("--wait-subscribers", type=whole_number(0), default=0, metavar="N",
                   help="before the first message, wait until every publisher has N subscribers")
    p.add_argument("--wait-timeout", type=non_negative_seconds, default=30.0, metavar="S",
                   help="wall s to wait for them, then publish anyway (default 30)")
    p.add_argument("--live", action="store_true", help="also serve the bag over the Foxglove WebSocket protocol")
    p.add_argument("--live-port", type=port_number, default=DEFAULT_PORT,
                   help=f"port of the live server (default {DEFAULT_PORT}; 0 = any free port)")
    p.add_argument("--live-host", default=DEFAULT_HOST,
                   help=f"interface of the live server (default {DEFAULT_HOST}, loopback only)")
    p.add_argument("--live-wait", action="store_true", help="with --live: start once a Foxglove client subscribes")
    p.add_argument("--live-linger", type=non_negative_seconds, default=2.0, metavar="S",
                   help="with --live: after the last message, serve until the subscribed clients have gone, "
                        "at most S seconds (default 2), so they receive the end of the bag")
    p.add_argument("--summary-json", default=None, metavar="FILE",
                   help="write what was published (per topic) to this file")
    p.add_argument("--quiet", action="store_true", help="no progress line")
    return p


def main(argv: list[str] | None = None) -> int:
    """0: replayed; 2: a usage mistake (an option, a topic not in the bag, no readable bag), nothing
    published; 1: the replay failed."""
    args = build_parser().parse_args(sys.argv[1:] if argv is None else argv)
    try:
        if args.domain_id is None:
            args.domain_id = default_domain_id()
        auth.run_key()                     # an unusable $HUMANOID_GAIT_RUN_KEY(_FILE): one line, exit 2
        replayer = Replayer(args)
    except (BagError, ConfigError) as error:   # no bag, nothing readable in it, a bad option: one line
        print(f"replay: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    except auth.RunKeyError as error:
        print(f"replay: {error}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as error:
        print(f"replay: {' '.join(str(error).split())}", file=sys.stderr)
        return 1
    if replayer.damage:                    # a damaged bag: the readable part is replayed (said so, always)
        print(f"replay: warning: {replayer.path}: {replayer.damage}; replaying the "
              f"{len(replayer.messages)} messages read", file=sys.stderr, flush=True)
    result = replayer.run()
    result["bag_complete"] = not replayer.damage
    result["bag_read"] = replayer.damage or None
    if args.summary_json:
        Path(args.summary_json).write_text(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
