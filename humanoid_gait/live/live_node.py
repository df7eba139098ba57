"""Live view of a running graph: a node that subscribes raw (serialized CDR) to the run's topics and
forwards every message to a Foxglove WebSocket server (humanoid_gait.live.foxglove_server), with its
sim-time stamp as log time. It only subscribes, so it never holds up the lockstep loop.

In a supervisor (bringup --live), on its executor:

    from humanoid_gait.live.live_node import LiveNode
    from humanoid_gait.live.foxglove_server import FoxgloveLive
    live = FoxgloveLive(port=args.live_port)              # 127.0.0.1 by default
    node = LiveNode(live)                                 # default context; context=... otherwise
    executor.add_node(node)
    ...
    executor.remove_node(node); node.destroy_node(); live.close()

On its own, in the run's ROS domain (same ROS_DOMAIN_ID, ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST):

    python -m humanoid_gait.live.live_node [--port 8765] [--host 127.0.0.1] [--ros-args ...]
"""
from __future__ import annotations

import argparse
import sys
from typing import Iterable, Optional

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.parameter import Parameter

from humanoid_gait import topics as T
from humanoid_gait.bag.cdr import stamp_reader
from humanoid_gait.bag.schema import ros_type_name, schema_text
from humanoid_gait.config import load_config
from humanoid_gait.nodes import contract as c
from humanoid_gait.nodes.auth import strip_trailer
from humanoid_gait.nodes.base import make_executor, spin_until

from .foxglove_server import DEFAULT_HOST, DEFAULT_PORT, FoxgloveLive


def default_topics() -> list[tuple[str, type]]:
    """Every data topic of the table, plus the visualizer's topics."""
    return [(t.name, t.msg_type) for t in T.TOPICS + T.VIZ_TOPICS]


class LiveNode(Node):
    """Raw subscriptions to `topics` [(name, message class)], forwarded to `live`."""

    def __init__(self, live: FoxgloveLive, topics: Optional[Iterable[tuple[str, type]]] = None, *,
                 tick_period: float | None = None, qos=c.DATA_QOS, context=None, node_name: str = T.LIVE,
                 use_global_arguments: bool = False):
        super().__init__(node_name, context=context, start_parameter_services=False, enable_rosout=False,
                         use_global_arguments=use_global_arguments,
                         parameter_overrides=[Parameter("start_type_description_service", value=False)],
                         automatically_declare_parameters_from_overrides=True)
        self.live = live
        if tick_period is None:                # the core's default simulation.dt
            tick_period = load_config()["simulation"]["dt"]
        self.tick_period_ns = int(round(tick_period * c.NS_PER_S))
        self.latest_ns = 0
        self.forwarded = 0
        self.errors = 0
        self.skipped = 0
        for name, msg_type in (default_topics() if topics is None else topics):
            type_name = ros_type_name(msg_type)
            schema = schema_text(type_name)
            live.channel(name, type_name, schema)        # advertised before the first message
            self.create_subscription(msg_type, name, self._forwarder(name, type_name, schema), qos, raw=True)

    def _forwarder(self, topic: str, type_name: str, schema: str):
        stamp_of = stamp_reader(type_name, self.tick_period_ns)
        forward = self.live.forward

        has_subscribers = self.live.has_subscribers

        def on_message(data: bytes) -> None:
            if not has_subscribers(topic):        # nobody watching: cost the run nothing
                self.skipped += 1
                return
            try:
                stamp = stamp_of(data)
                if stamp is None:
                    stamp = self.latest_ns
                elif stamp > self.latest_ns:
                    self.latest_ns = stamp
                forward(topic, type_name, schema, strip_trailer(data), stamp)      # CDR as in the bag
                self.forwarded += 1
            except Exception as error:        # a viewer problem must never take the run down
                self.errors += 1
                if self.errors <= 5:
                    self.get_logger().error(f"{topic}: cannot forward: {error!r}")
        return on_message


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    ros_args: list[str] = []
    if "--ros-args" in argv:
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    p = argparse.ArgumentParser(prog="python -m humanoid_gait.live.live_node",
                                description="Forward a running humanoid_gait graph to Foxglove over WebSocket")
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"WebSocket port (default {DEFAULT_PORT}; 0 = any free port)")
    p.add_argument("--host", default=DEFAULT_HOST, help=f"interface to listen on (default {DEFAULT_HOST}, loopback only)")
    p.add_argument("--tick-period", type=float, default=None,
                   help="s per tick (stamps of array messages; default: the core config's simulation.dt)")
    args = p.parse_args(argv)
    rclpy.init(args=["live_node"] + ros_args)
    live = FoxgloveLive(port=args.port, host=args.host)
    node = None
    try:
        node = LiveNode(live, tick_period=args.tick_period, use_global_arguments=True)
        print(f"[live] Foxglove WebSocket server on {live.url}", flush=True)
        executor = make_executor()
        executor.add_node(node)
        spin_until(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.destroy_node()
        live.close()
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
