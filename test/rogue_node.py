"""A rogue rclpy node for the intrusion tests: in a run's ROS domain, it follows /clock and, at the
current tick, forges torques and joint states, stop / fault / report / ready / status messages,
malformed JSON on every handshake topic, and replays the run's own signed messages. It runs in the
test process on its own context and thread; `sent` counts what it published per topic."""
from __future__ import annotations

import json
import threading
import time
from collections import Counter

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState
from std_msgs.msg import Float64MultiArray, String

from humanoid_gait import topics as T
from humanoid_gait.nodes import codec
from humanoid_gait.nodes import contract as c

NAME = "rogue"
TICK_NS = 10_000_000
MALFORMED = ["not json", "[1, 2, 3]", '{"nonode": 1}', "null", '{"node": "plant", "seq": 1, "mac": "00"}']
HUGE = "x" * (1 << 20)                # once per handshake topic
CONTROL_EVERY = 10                    # ticks between two rounds of forged handshake messages
# subscribers each publisher waits for before the first forgery (a --no-viz run's nodes and bringup)
RECEIVERS = {T.TORQUES.name: 2, T.JOINT_STATES.name: 3, c.STOP: 6, c.FAULT: 1, c.REPORT: 6, c.READY: 2,
             c.STATUS: 1}


def forged_control(k: int) -> dict[str, list[str]]:
    """What the rogue sends on each handshake topic at tick k (plain JSON, as the run sent it unsigned)."""
    reports = [json.dumps({"node": n, "pid": 1, "published": {}, "ticks": 0, "rejected": {}, "rejections": [],
                           "lockstep_errors": [], "failure": ""}) for n in (*c.STAGE_NODES, c.RECORDER)]
    return {
        c.STOP: [json.dumps({"abort": True}), json.dumps({"reason": "forged", "abort": True, "lost": [c.PLANT]}),
                 json.dumps({"reason": "forged stop"})],
        c.FAULT: [json.dumps({"node": c.TORQUE, "pid": 1, "kind": "stalled", "tick": k, "waiting_for": [T.TORQUES.name],
                              "publishers": [c.PLANT], "waited_s": 9.0}),
                  json.dumps({"node": c.CONTROLLER, "pid": 1, "kind": "failed", "tick": k, "message": "forged"})],
        c.REPORT: reports,
        c.READY: [json.dumps({"node": "ghost", "pid": 1})],
        c.STATUS: [json.dumps({"tick": 10**9, "t": 0.0, "phase": 0, "cycles": 99, "wall_s": 1.0})],
    }


class Rogue:
    """Start with start(domain); once every publisher has its RECEIVERS, forges data at every tick
    seen on /clock (handshake messages every CONTROL_EVERY ticks) until stop()."""

    def __init__(self):
        self.sent: Counter = Counter()
        self.replayed: Counter = Counter()
        self.tick = -1
        self.ticks_forged = 0
        self.error: BaseException | None = None
        self._stop = threading.Event()
        self._captured: dict[str, bytes] = {}
        self._thread = None

    def start(self, domain: int) -> None:
        self.context = Context()
        rclpy.init(context=self.context, domain_id=domain)
        self.node = rclpy.create_node(NAME, context=self.context, start_parameter_services=False, enable_rosout=False)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        self.node.create_subscription(Clock, T.CLOCK.name, self._on_clock, c.DATA_QOS)
        self.pubs = {T.TORQUES.name: self.node.create_publisher(Float64MultiArray, T.TORQUES.name, c.DATA_QOS),
                     T.JOINT_STATES.name: self.node.create_publisher(JointState, T.JOINT_STATES.name, c.DATA_QOS)}
        for topic in (c.STOP, c.FAULT, c.REPORT, c.READY, c.STATUS):
            self.pubs[topic] = self.node.create_publisher(String, topic, c.LATCHED_QOS)
        # the run's own signed messages, captured to be replayed later
        for topic, msg_type, qos in ((T.TORQUES.name, Float64MultiArray, c.DATA_QOS), (c.STATUS, String, c.LATCHED_QOS)):
            self.node.create_subscription(msg_type, topic, lambda data, t=topic: self._captured.setdefault(t, data),
                                          qos, raw=True)
        self.raw_pubs = {T.TORQUES.name: self.node.create_publisher(Float64MultiArray, T.TORQUES.name, c.DATA_QOS),
                         c.STATUS: self.node.create_publisher(String, c.STATUS, c.LATCHED_QOS)}
        self.torques = codec.ArrayCodec(T.TORQUES.layout)
        self.joints = codec.JointStateCodec(c.TickClock(TICK_NS / 1e9))
        self._thread = threading.Thread(target=self._spin, daemon=True)
        self._thread.start()

    def matched(self, receivers: dict[str, int]) -> bool:
        """Whether each of the rogue's publishers has at least that many subscribers."""
        return all(self.pubs[t].get_subscription_count() >= n for t, n in receivers.items())

    def _on_clock(self, msg) -> None:
        self.tick = (msg.clock.sec * 1_000_000_000 + msg.clock.nanosec) // TICK_NS

    def _spin(self) -> None:
        last = -1
        try:
            while not self._stop.is_set():
                self.executor.spin_once(timeout_sec=0.005)
                if self.tick > last and self.tick >= 0 and (self.ticks_forged or self.matched(RECEIVERS)):
                    last = self.tick
                    self._forge(self.tick)
        except BaseException as error:       # reported by the test
            self.error = error

    def _forge(self, k: int) -> None:
        t = k * TICK_NS / 1e9
        self._publish(T.TORQUES.name, self.torques.encode(k, t, np.full(12, 1e6)))
        self._publish(T.JOINT_STATES.name, self.joints.encode(k, np.full(12, 0.5), np.zeros(12)))
        if self.ticks_forged % CONTROL_EVERY == 0:
            for topic, texts in forged_control(k).items():
                for text in texts:
                    self._publish(topic, String(data=text))
            for topic in (c.STOP, c.FAULT, c.REPORT, c.READY, c.STATUS):
                for text in MALFORMED + ([HUGE] if not self.ticks_forged else []):
                    self._publish(topic, String(data=text))
        for topic, data in self._captured.items():          # replays of the run's own messages
            self.raw_pubs[topic].publish(data)
            self.replayed[topic] += 1
        self.ticks_forged += 1

    def _publish(self, topic: str, msg) -> None:
        self.pubs[topic].publish(msg)
        self.sent[topic] += 1

    def wait(self, condition, what: str, deadline_s: float) -> None:
        deadline = time.monotonic() + deadline_s
        while not condition():
            if self.error is not None:
                raise self.error
            assert time.monotonic() < deadline, f"rogue: {what} within {deadline_s} s"
            time.sleep(0.01)

    def stop(self) -> None:
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout=30)
        rclpy.try_shutdown(context=self.context)
