"""What every node of the graph shares: parameters, the core config, the ready/report handshake, the
lockstep input buffer, counted publishers, and the process entry point. No physics here."""
from __future__ import annotations

import json
import os
from collections import Counter
from typing import Any, Callable, Iterable

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future

from . import contract as c

# Parameters the nodes themselves use; every other parameter is a core config key (dotted) and is
# handed to humanoid_gait.config.load_config as an override.
NODE_PARAMETERS: dict[str, Any] = {
    "tick_period": 0.01,          # s; sim time of tick k is k * tick_period
    "expect_recorder": False,     # count the recorder among the subscribers every link must match
    "walker_config": "",          # path of the core config (ROS 2 parameter file); "" = core default
    "real_time": False,           # plant: pace ticks to the wall clock instead of running flat out
    "cycles": 2,                  # plant: stop after this many completed gait cycles (0 = no limit)
    "seconds": 0.0,               # plant: stop at this sim time (0 = no limit)
    "max_ticks": 0,               # plant: stop after this many ticks (0 = no limit)
    "status_every": 100,          # plant: ticks between status messages
    "bag_path": "",               # recorder: output .mcap
    "drain_timeout": 10.0,        # recorder: wall s to wait for messages still in flight at the end
}
ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}
LINK_POLL_PERIOD = 0.02           # s of wall time between link-matching checks before tick 0


class LockstepError(RuntimeError):
    pass


class TickInputs:
    """Collects the inputs of each tick; hands over tick k exactly once, when all have arrived, in
    increasing tick order. A duplicate, a stale or an out-of-order tick is a LockstepError."""

    def __init__(self, names: Iterable[str], first_tick: int = 0):
        self.names = frozenset(names)
        self.next_tick = first_tick
        self._pending: dict[int, dict[str, Any]] = {}

    def put(self, tick: int, name: str, value: Any) -> dict[str, Any] | None:
        if tick < self.next_tick:
            raise LockstepError(f"{name}: tick {tick} arrived after tick {self.next_tick - 1} was used")
        slot = self._pending.setdefault(tick, {})
        if name in slot:
            raise LockstepError(f"{name}: tick {tick} received twice")
        slot[name] = value
        if len(slot) < len(self.names):
            return None
        if tick != self.next_tick:
            raise LockstepError(f"tick {tick} complete while tick {self.next_tick} is still missing inputs")
        del self._pending[tick]
        self.next_tick += 1
        return slot


def wall_clock() -> Clock:
    """Timers on this clock run before /clock exists and regardless of use_sim_time."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def load_core_config(node: Node, overrides: dict[str, Any]):
    from humanoid_gait.config import load_config  # core import kept out of module import time
    path = node.get_parameter("walker_config").value
    return load_config(path, overrides=overrides) if path else load_config(overrides=overrides)


class GraphNode(Node):
    """A node of the humanoid_gait graph (one per stage, plus the recorder)."""

    def __init__(self, name: str, parameters: dict[str, Any] | None = None, *,
                 sim_time_default: bool = True):
        overrides = {"start_type_description_service": False}
        in_process = parameters is not None
        if in_process:
            overrides.update(parameters)
            overrides.setdefault("use_sim_time", sim_time_default)
        super().__init__(
            name,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
            use_global_arguments=not in_process,
            allow_undeclared_parameters=True,
            automatically_declare_parameters_from_overrides=True,
            start_parameter_services=False,
            enable_rosout=False,
        )
        for key, default in NODE_PARAMETERS.items():
            if not self.has_parameter(key):
                self.declare_parameter(key, default)
        if not in_process and "use_sim_time" not in self._parameter_overrides:
            # constructor overrides would beat the command line, so the default is set afterwards
            self.set_parameters([Parameter("use_sim_time", value=sim_time_default)])
        self.tick_clock = c.TickClock(self.param("tick_period"))
        self.published: Counter = Counter()
        self.lockstep_errors: list[str] = []
        self.reported = False
        self._data_pubs: dict[str, Any] = {}
        self._link_checks: list[tuple[str, Callable[[], bool]]] = []
        self._ready_pub = self.create_publisher(c.CONTROL_TYPE, c.READY, c.LATCHED_QOS)
        self._report_pub = self.create_publisher(c.CONTROL_TYPE, c.REPORT, c.LATCHED_QOS)
        self._link_timer = None

    # --- parameters -------------------------------------------------------------------------------
    def param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def core_overrides(self) -> dict[str, Any]:
        """Every parameter that is neither the node's nor ROS's own: a dotted core config key."""
        names = self.list_parameters([], 0).names
        return {n: self.get_parameter(n).value for n in names
                if n not in NODE_PARAMETERS and n not in ROS_PARAMETERS and not n.startswith("qos_overrides")}

    def core_config(self):
        return load_core_config(self, self.core_overrides())

    # --- wiring -----------------------------------------------------------------------------------
    def expected_subscribers(self, topic: c.Topic) -> int:
        return len(topic.subscribers) + (1 if self.param("expect_recorder") else 0)

    def publish_data(self, topic: str, msg) -> None:
        self._data_pubs[topic].publish(msg)
        self.published[topic] += 1

    def add_output(self, topic: c.Topic):
        pub = self.create_publisher(topic.msg_type, topic.name, c.DATA_QOS)
        self._data_pubs[topic.name] = pub
        self.published[topic.name] += 0
        wanted = self.expected_subscribers(topic) if topic.in_loop else 0
        if wanted:
            self._link_checks.append((f"{topic.name} -> {wanted} subscribers",
                                      lambda: pub.get_subscription_count() >= wanted))
        return pub

    def add_input(self, topic: c.Topic, callback: Callable, *, raw: bool = False):
        sub = self.create_subscription(topic.msg_type, topic.name, callback, c.DATA_QOS, raw=raw)
        self._link_checks.append((f"{topic.name} <- publisher", lambda: sub.get_publisher_count() >= 1))
        return sub

    def start_link_check(self) -> None:
        """Poll until every link of this node is matched at both of its ends, then announce ready."""
        self._link_timer = self.create_timer(LINK_POLL_PERIOD, self._check_links, clock=wall_clock())
        self._check_links()

    def missing_links(self) -> list[str]:
        return [label for label, matched in self._link_checks if not matched()]

    def _check_links(self) -> None:
        if self._link_timer is None or self.missing_links():
            return
        self.destroy_timer(self._link_timer)
        self._link_timer = None
        self._ready_pub.publish(c.CONTROL_TYPE(data=json.dumps({"node": self.get_name(), "pid": os.getpid()})))
        self.on_links_ready()

    def on_links_ready(self) -> None:
        """Hook: all links of this node are matched."""

    # --- lockstep / reports -------------------------------------------------------------------------
    def lockstep_error(self, error: Exception) -> None:
        self.lockstep_errors.append(str(error))
        self.get_logger().error(f"lockstep violated: {error}")

    def report(self, **extra) -> dict:
        body = {"node": self.get_name(), "pid": os.getpid(), "published": dict(self.published),
                "lockstep_errors": self.lockstep_errors, **extra}
        self._report_pub.publish(c.CONTROL_TYPE(data=json.dumps(body)))
        self.reported = True
        return body

    def close(self) -> None:
        """Hook: release resources before the node is destroyed (the recorder finalises its bag)."""


class StageNode(GraphNode):
    """A stage that computes one output set per tick from its lockstep inputs, then reports when the
    plant has reported the end of the run."""

    def __init__(self, name: str, parameters: dict[str, Any] | None = None):
        super().__init__(name, parameters)
        self.report_sub = self.create_subscription(c.CONTROL_TYPE, c.REPORT, self._on_report, c.LATCHED_QOS)

    def _on_report(self, msg) -> None:
        body = json.loads(msg.data)
        if body.get("node") == c.PLANT and not self.reported:
            self.report(ticks=self.ticks_done())

    def ticks_done(self) -> int:
        return 0


def make_executor(kind: str | None = None):
    """rclpy's EventsExecutor (several times faster here), else the SingleThreadedExecutor.
    Never the MultiThreadedExecutor: it stalls in this rclpy release."""
    kind = kind or os.environ.get("HUMANOID_GAIT_EXECUTOR", "events")
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    return SingleThreadedExecutor()


SPIN_SLICE = 0.25   # s; see spin_until


def spin_until(executor, future=None) -> None:
    """Spin until `future` is done or the context shuts down (Ctrl-C, SIGTERM: rclpy's handlers).

    In slices with a timeout: this release's EventsExecutor runs no timers under spin() and
    busy-waits in spin_until_future_complete() without a timeout; with one it behaves."""
    future = future if future is not None else Future()
    try:
        while rclpy.ok() and not future.done():
            executor.spin_until_future_complete(future, timeout_sec=SPIN_SLICE)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass


def run_node(node_factory: Callable[[], GraphNode], argv: list[str] | None = None) -> int:
    """Entry point of a node process: `python -m humanoid_gait.nodes.<name> [--ros-args ...]`."""
    rclpy.init(args=argv)
    node = None
    try:
        node = node_factory()
        executor = make_executor()
        executor.add_node(node)
        spin_until(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
