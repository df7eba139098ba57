"""Serve a run over the Foxglove WebSocket protocol (package `foxglove-sdk`), on the loopback
interface by default.

Messages go out exactly as the recorder writes them: serialized CDR with their rosbag2-style
`ros2msg` schema (humanoid_gait.bag.schema), so the Foxglove app decodes them like a bag of the run.
One channel per topic, created on first use. The log time of a message is its sim-time stamp (ns),
and the server advertises the Time capability and broadcasts the sim time as it advances, so the
app's clock follows the simulation.

    live = FoxgloveLive(port=8765)                       # port 0: any free port (see live.port)
    live.forward(topic, "visualization_msgs/msg/MarkerArray", schema_text, cdr_bytes, log_time_ns)
    live.close()

`forward_bag(live, path)` streams a recorded .mcap through the same server (replay --live).
"""
from __future__ import annotations

import logging
import threading
import time
from pathlib import Path
from typing import Callable

import foxglove
from foxglove.websocket import Capability
from mcap.reader import make_reader

from humanoid_gait.bag.schema import schema_text as lookup_schema

DEFAULT_HOST = "127.0.0.1"
DEFAULT_PORT = 8765
LOOPBACK = ("127.0.0.1", "localhost", "::1")
SERVER_NAME = "humanoid_gait"

log = logging.getLogger(__name__)


class FoxgloveLive:
    """A Foxglove WebSocket server with one CDR channel per forwarded topic. Thread-safe."""

    def __init__(self, port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, name: str = SERVER_NAME,
                 broadcast_time: bool = True, message_backlog_size: int | None = None):
        if host not in LOOPBACK:
            log.warning("Foxglove server on %s: reachable from other machines (the default is %s)", host, DEFAULT_HOST)
        self._foxglove = foxglove
        self.context = foxglove.Context()           # own context: channels of this server only
        self._time = broadcast_time
        self.server = foxglove.start_server(
            name=name, host=host, port=int(port), context=self.context,
            capabilities=[Capability.Time] if broadcast_time else [],
            message_backlog_size=message_backlog_size)
        self.host = host
        self.channels: dict[str, object] = {}
        self.counts: dict[str, int] = {}
        self._latest_ns = -1
        self._lock = threading.Lock()
        self.closed = False

    @property
    def port(self) -> int:
        return self.server.port

    @property
    def url(self) -> str:
        host = f"[{self.host}]" if ":" in self.host else self.host
        return f"ws://{host}:{self.port}"

    def channel(self, topic: str, type_name: str, schema_text: str | None = None):
        """The topic's channel (created on first use; the schema defaults to the installed .msg files)."""
        ch = self.channels.get(topic)
        if ch is None:
            with self._lock:
                ch = self.channels.get(topic)
                if ch is None:
                    if schema_text is None:
                        schema_text = lookup_schema(type_name)
                    schema = self._foxglove.Schema(name=type_name, encoding="ros2msg",
                                                   data=schema_text.encode() if isinstance(schema_text, str) else bytes(schema_text))
                    ch = self._foxglove.Channel(topic, schema=schema, message_encoding="cdr", context=self.context)
                    self.channels[topic] = ch
                    self.counts[topic] = 0
        return ch

    def forward(self, topic: str, type_name: str, schema_text: str | None, cdr: bytes, log_time_ns: int) -> None:
        """Send one serialized message (CDR with its encapsulation header) to every subscribed client."""
        if self.closed:
            return
        ch = self.channel(topic, type_name, schema_text)
        log_time_ns = int(log_time_ns)
        if self._time and log_time_ns > self._latest_ns:
            self._latest_ns = log_time_ns
            self.server.broadcast_time(log_time_ns)
        ch.log(bytes(cdr), log_time=log_time_ns)
        self.counts[topic] += 1

    def has_subscribers(self, topic: str | None = None) -> bool:
        """Whether a client subscribes to `topic` (any channel when None)."""
        if topic is None:
            return any(ch.has_sinks() for ch in self.channels.values())
        ch = self.channels.get(topic)
        return bool(ch is not None and ch.has_sinks())

    def wait_for_subscriber(self, topic: str | None = None, timeout: float = 0.0, poll: float = 0.05) -> bool:
        """Poll until a client subscribes to `topic` (any channel when None), or `timeout` s pass
        (0: wait for ever). For replay: the server does not buffer messages for late subscribers."""
        deadline = time.monotonic() + timeout if timeout > 0 else None
        while True:
            chans = [self.channels[topic]] if topic in self.channels else ([] if topic else list(self.channels.values()))
            if any(ch.has_sinks() for ch in chans):
                return True
            if deadline is not None and time.monotonic() >= deadline:
                return False
            time.sleep(poll)

    def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        for ch in self.channels.values():
            try:
                ch.close()
            except Exception:
                pass
        self.server.stop()


def start_live(port: int = DEFAULT_PORT, host: str = DEFAULT_HOST, **kwargs) -> FoxgloveLive:
    return FoxgloveLive(port=port, host=host, **kwargs)


def advertise_bag(live: FoxgloveLive, path: str | Path, topics=None) -> list[str]:
    """Create the server's channels for the bag's topics (with the bag's schemas) before any message
    is sent, so a client can subscribe first. Returns the topics."""
    with open(path, "rb") as f:
        summary = make_reader(f).get_summary()
    if summary is None:
        return []
    out = []
    for channel in summary.channels.values():
        if topics is not None and channel.topic not in topics:
            continue
        schema = summary.schemas.get(channel.schema_id)
        live.channel(channel.topic, schema.name if schema else "", schema.data.decode() if schema else "")
        out.append(channel.topic)
    return out


def forward_bag(live: FoxgloveLive, path: str | Path, rate: float = 1.0, topics=None,
                should_stop: Callable[[], bool] | None = None, sleep: Callable[[float], None] = time.sleep) -> int:
    """Stream a recorded .mcap through `live`, paced by log time (`rate` x real time; 0 = as fast as
    possible), each channel with the bag's own schema. Returns the number of messages sent.

    replay --live:  live = FoxgloveLive(port); advertise_bag(live, bag); forward_bag(live, bag, rate)
    """
    advertise_bag(live, path, topics)
    sent = 0
    with open(path, "rb") as f:
        reader = make_reader(f)
        wall0 = log0 = None
        for schema, channel, message in reader.iter_messages(topics=topics, log_time_order=True):
            if should_stop is not None and should_stop():
                break
            if rate > 0:
                if wall0 is None:
                    wall0, log0 = time.monotonic(), message.log_time
                delay = (message.log_time - log0) / 1e9 / rate - (time.monotonic() - wall0)
                if delay > 0:
                    sleep(delay)
            live.forward(channel.topic, schema.name if schema else "", schema.data.decode() if schema else "",
                         message.data, message.log_time)
            sent += 1
    return sent
