"""The /clock probe and the paced /clock publisher of the real-time section, each its own process
in the graph's ROS domain:

    python -m benchmarks.clock probe JSON [--timeout S]
    python -m benchmarks.clock publisher SECONDS --tick-period DT [--result JSON]

The probe records when each /clock arrives (the tick jitter and lag at a subscriber); the publisher,
with nothing else running, is the real-time delivery floor.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import rclpy
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.signals import SignalHandlerOptions
from rosgraph_msgs.msg import Clock as ClockMsg
from std_msgs.msg import String

from humanoid_gait.nodes.process import make_executor
from humanoid_gait.nodes.contract import READY, REPORT
from humanoid_gait.realtime import take_priority_from_env, wait_until

from .common import NS_PER_S, stats
from .processes import PROBE_READY


def run_publisher(seconds: float, tick_period: float, result_path: str | None) -> int:
    """/clock once per tick for `seconds`, paced as the plant paces its ticks in real time (sleep,
    then spin the last realtime.SPIN_S), once the probe subscribes; then the plant's end report."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_clock_publisher", start_parameter_services=False, enable_rosout=False,
                             parameter_overrides=[Parameter("start_type_description_service", value=False)])
    clock_pub = node.create_publisher(ClockMsg, "/clock", QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE))
    report_pub = node.create_publisher(String, REPORT, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    limit = time.monotonic() + 60.0
    while clock_pub.get_subscription_count() < 1 and time.monotonic() < limit:
        time.sleep(0.01)
    msg = ClockMsg()
    period_ns = int(round(tick_period * NS_PER_S))
    lateness = []
    take_priority_from_env()
    start = time.perf_counter()
    for k in range(int(round(seconds / tick_period))):
        due = start + k * tick_period
        wait_until(due)
        lateness.append(time.perf_counter() - due)
        msg.clock.sec, msg.clock.nanosec = divmod(k * period_ns, NS_PER_S)
        clock_pub.publish(msg)
    report_pub.publish(String(data=json.dumps({"node": "plant"})))
    if result_path:
        Path(result_path).write_text(json.dumps({"start_lateness_s": stats(lateness)}))
    time.sleep(1.0)                     # the latched report reaches the probe before this process goes
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def run_probe(path: str, timeout: float) -> int:
    """Record (stamp, arrival) of every /clock message and the graph's ready/report handshake until
    the plant reports (or `timeout` s), then write them to `path`."""
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"bench_clock_probe_{os.getpid()}", start_parameter_services=False, enable_rosout=False,
                             parameter_overrides=[Parameter("start_type_description_service", value=False)])
    data_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    clock_rx, ready, state = [], {}, {"plant_report": None}

    def on_clock(msg) -> None:
        clock_rx.append((msg.clock.sec * NS_PER_S + msg.clock.nanosec, time.monotonic()))

    def on_ready(msg) -> None:
        body = json.loads(msg.data)
        ready.setdefault(body.get("node", "?"), {"monotonic": time.monotonic(), "pid": body.get("pid")})

    def on_report(msg) -> None:
        if json.loads(msg.data).get("node") == "plant" and state["plant_report"] is None:
            state["plant_report"] = time.monotonic()

    node.create_subscription(ClockMsg, "/clock", on_clock, data_qos)
    node.create_subscription(String, READY, on_ready, latched)
    node.create_subscription(String, REPORT, on_report, latched)
    executor = make_executor("single")         # spun once at a time
    executor.add_node(node)
    take_priority_from_env()
    print(PROBE_READY, flush=True)
    limit = time.monotonic() + timeout
    try:
        while state["plant_report"] is None and time.monotonic() < limit:
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    Path(path).write_text(json.dumps({"clock": clock_rx, "ready": ready, **state}))
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.clock",
                                description="the /clock probe or the paced /clock publisher (started by the bench)")
    sub = p.add_subparsers(dest="what", required=True)
    pp = sub.add_parser("probe", help="record every /clock arrival until the plant reports")
    pp.add_argument("path", help="JSON file of the arrivals")
    pp.add_argument("--timeout", type=float, default=120.0, help="wall s before giving up on the report")
    pb = sub.add_parser("publisher", help="publish /clock once per tick, paced to the wall clock")
    pb.add_argument("seconds", type=float, help="s to publish")
    pb.add_argument("--tick-period", type=float, required=True, help="s per tick (the core's simulation.dt)")
    pb.add_argument("--result", default=None, help="JSON file of the publisher's own lateness")
    a = p.parse_args(argv)
    if a.what == "probe":
        return run_probe(a.path, a.timeout)
    return run_publisher(a.seconds, a.tick_period, a.result)


if __name__ == "__main__":
    sys.exit(main())
