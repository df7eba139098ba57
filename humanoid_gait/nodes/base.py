"""What every node of the graph shares: parameters, the core config, the ready/report handshake, the
lockstep input buffer, counted publishers, and the process entry point. No physics here."""
from __future__ import annotations

import json
import os
import time
import traceback
import weakref
from collections import Counter
from typing import Any, Callable, Iterable

import numpy as np
import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.task import Future
import rclpy.serialization  # noqa: F401 - the codecs use it; imported at set-up, not in the first tick

from . import codec
from . import contract as c
from .codec import BadMessage, check_finite_output, check_finite_values
from .codec import all_finite

# Parameters the nodes themselves use; every other parameter is a core config key (dotted) and is
# handed to humanoid_gait.config.load_config as an override.
NODE_PARAMETERS: dict[str, Any] = {
    "expect_recorder": False,     # count the recorder among the subscribers every link must match
    "walker_config": "",          # path of the core config (ROS 2 parameter file); "" = core default
    "real_time": False,           # plant: pace ticks to the wall clock instead of running flat out
    "cycles": 2,                  # plant: stop after this many completed gait cycles (0 = no limit)
    "seconds": 0.0,               # plant: stop at this sim time (0 = no limit)
    "max_ticks": 0,               # plant: stop after this many ticks (0 = no limit)
    "status_every": 100,          # plant: ticks between status messages
    "bag_path": "",               # recorder: output .mcap
    "drain_timeout": 10.0,        # recorder: wall s to wait for messages still in flight at the end
    # --- visualizer and controller selection (issues 4 and 7) ---
    "expect_visualizer": False,   # plant: wait for the visualizer's ready (and its links) before tick 0
    "record_viz": False,          # recorder: also record /viz/walker and /viz/tracking
    "controller": "",             # controller node: registry spec; "" = simulation.controller
    # --- faults ---
    "tick_timeout": 5.0,          # wall s a stage (or the plant) waits for an input of its tick before it
                                  # reports a stall on /humanoid_gait/fault (bringup then ends the run)
    "nice": 0,                    # niceness added to the node's own process at start (not composed): the
                                  # observers (recorder, visualizer; config/nodes.yaml) yield the CPU to
                                  # the loop, whose stages wait for each other
}
ROS_PARAMETERS = {"use_sim_time", "start_type_description_service"}
LINK_POLL_PERIOD = 0.02           # s of wall time between link-matching checks before tick 0

# --- faults: parameter checks, rejected inputs, stalls, failures ---------------------------------------
# /humanoid_gait/fault (std_msgs/String JSON, latched) from any node:
#   {"node", "pid", "kind": "stalled", "tick", "waiting_for": [topic...], "publishers": [node...], "waited_s"}
#   {"node", "pid", "kind": "resumed", "tick"}            (a stalled node got its input after all)
#   {"node", "pid", "kind": "failed", "tick", "message"}  (a stage could not compute its tick)
# bringup answers a fault by publishing /humanoid_gait/stop with "abort": true (and "lost": [nodes that
# are dead or hung]); every node then reports at once, the recorder drains what the others report and
# finalises the bag.
FAULT = "/humanoid_gait/fault"
MAX_LOGGED_REJECTIONS = 20        # per node: the first ones are logged and reported with their reason
# Types and ranges of the node parameters (a parameter not listed only has to keep its default's type).
PARAMETER_RULES: dict[str, tuple[type, float | None, bool]] = {   # name: (type, lower bound, bound inclusive)
    "cycles": (int, 0, True),
    "seconds": (float, 0.0, True),
    "max_ticks": (int, 0, True),
    "status_every": (int, 1, True),
    "drain_timeout": (float, 0.0, False),
    "tick_timeout": (float, 0.0, False),
    "nice": (int, 0, True),
}


def check_node_parameter(key: str, value: Any) -> Any:
    """The value of node parameter `key`, normalised (an int for a float parameter becomes a float), or
    ConfigError naming key, value and what was expected."""
    from humanoid_gait.config import ConfigError
    import math
    default = NODE_PARAMETERS.get(key, False if key == "use_sim_time" else None)
    kind, low, inclusive = PARAMETER_RULES.get(key, (type(default), None, True))

    given = value

    def fail(expected: str):
        raise ConfigError(f"{key} = {given!r}: expected {expected}")

    if kind is bool:
        if not isinstance(value, bool):
            fail("true or false")
        return value
    if kind is str:
        if not isinstance(value, str):
            fail("a string")
        return value
    if kind in (int, float):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            fail("a whole number" if kind is int else "a number")
        if not math.isfinite(value):
            fail("a finite number")
        if kind is int:
            if value != int(value):
                fail("a whole number")
            value = int(value)
        else:
            value = float(value)
        if low is not None and (value < low or (value == low and not inclusive)):
            what = "a whole number" if kind is int else "a number"
            fail(f"{what} {'>=' if inclusive else '>'} {low:g}")
        return value
    return value


def split_parameters(params: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any]]:
    """(node parameters, checked and normalised; core overrides, left to load_config) of a node's
    parameters. A key that is neither a node parameter, a ROS one nor a dotted core key is unknown."""
    from humanoid_gait.config import ConfigError
    import difflib
    node, core = {}, {}
    for key, value in params.items():
        if key in NODE_PARAMETERS or key in ROS_PARAMETERS:
            node[key] = check_node_parameter(key, value) if key != "start_type_description_service" else value
        elif "." in key or key.startswith("qos_overrides"):
            core[key] = value
        else:
            near = difflib.get_close_matches(key, list(NODE_PARAMETERS), n=1, cutoff=0.7)
            if not near:                      # a core key without its section: mass -> walker.mass
                from humanoid_gait.config import flatten, load_config
                near = sorted((k for k in flatten(load_config()) if k.endswith("." + key)), key=len)[:2]
            hint = f" (did you mean {' or '.join(near)}?)" if near else ""
            raise ConfigError(f"{key} = {value!r}: unknown parameter{hint}; node parameters are "
                              f"{', '.join(sorted(NODE_PARAMETERS))}, core keys are dotted (walker.mass)")
    return node, core
# --- end faults ----------------------------------------------------------------------------------------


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
        if tick > self.next_tick:
            # in lockstep no input of tick k + 1 exists before this stage has completed tick k (the
            # plant starts k + 1 only with the torques of k), so this one is out of order: keeping it
            # would make the genuine message of that tick look like a duplicate
            raise LockstepError(f"{name}: tick {tick} arrived while tick {self.next_tick} is being collected")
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


def scheduling_policy() -> str:
    """The calling thread's policy as humanoid_gait.realtime names it ("fifo:10", "other", ...)."""
    from humanoid_gait.realtime import policy
    return policy()


def wall_clock() -> Clock:
    """Timers on this clock run before /clock exists and regardless of use_sim_time."""
    return Clock(clock_type=ClockType.STEADY_TIME)


def load_core_config(node: Node, overrides: dict[str, Any]):
    from humanoid_gait.config import load_config  # core import kept out of module import time
    path = node.get_parameter("walker_config").value
    return load_config(path, overrides=overrides) if path else load_config(overrides=overrides)


def core_config_of(params: dict[str, Any]):
    """The core config a node with parameters `params` runs on (its walker_config and dotted overrides)."""
    from humanoid_gait.config import load_config  # core import kept out of module import time
    node_params, core = split_parameters(dict(params))
    return load_config(node_params.get("walker_config") or None, overrides=core)


class GraphNode(Node):
    """A node of the humanoid_gait graph (one per stage, plus the recorder)."""

    _alive: "weakref.WeakSet[GraphNode]" = weakref.WeakSet()

    @classmethod
    def nodes_in_process(cls) -> int:
        """How many graph nodes this process holds (1 per process; all of them composed)."""
        return len(cls._alive)

    def destroy_node(self):
        GraphNode._alive.discard(self)
        return super().destroy_node()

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
        for key in NODE_PARAMETERS:            # faults: types and ranges (ConfigError names the key)
            check_node_parameter(key, self.param(key))
        if not in_process and self.param("nice"):
            os.nice(int(self.param("nice")))
        # the tick period is the core's simulation.dt (sim time of tick k = k * dt)
        self.tick_clock = c.TickClock(self.core_config()["simulation"]["dt"])
        self.published: Counter = Counter()
        self.lockstep_errors: list[str] = []
        # --- faults ---
        self.rejected: Counter = Counter()     # rejected input messages per topic
        self.rejected_total = 0
        self.rejections: list[str] = []        # the first MAX_LOGGED_REJECTIONS reasons
        self.accepted: Counter = Counter()     # input messages acted on, per topic
        self.failure = ""                      # why this node could not go on ("" = fine)
        self.watch_ticks = False               # arm the tick watchdog on the first accepted input
        self.tick_timeout = float(self.param("tick_timeout"))
        self._lockstep_inputs: list[str] = []
        self._current_topic = "?"
        self._watch_timer = None
        self._last_progress = 0.0
        self._stalled = False
        self._fault_pub = self.create_publisher(c.CONTROL_TYPE, FAULT, c.LATCHED_QOS)
        self.create_subscription(c.CONTROL_TYPE, c.STOP, self._on_stop_request, c.LATCHED_QOS)
        # --- end faults ---
        self.reported = False
        self._data_pubs: dict[str, Any] = {}
        self._link_checks: list[tuple[str, Callable[[], bool]]] = []
        self._ready_pub = self.create_publisher(c.CONTROL_TYPE, c.READY, c.LATCHED_QOS)
        self._report_pub = self.create_publisher(c.CONTROL_TYPE, c.REPORT, c.LATCHED_QOS)
        self._link_timer = None
        GraphNode._alive.add(self)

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
        check_finite_output(topic, msg)        # faults: never pass a NaN/Inf on (NumericalFailure)
        self._data_pubs[topic].publish(msg)
        self.published[topic] += 1

    def publish_cdr(self, topic: str, encoded) -> None:
        """Publish a serialized message: `encoded` = (CDR bytes, the values they carry) as an
        encoder's cdr() returns it. The same checks as publish_data, without rclpy's conversion."""
        data, values = encoded
        if not (isinstance(values, np.ndarray) and all_finite(values)):
            check_finite_values(topic, values)     # faults: never pass a NaN/Inf on (NumericalFailure)
        self._data_pubs[topic].publish(data)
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

    def add_input(self, topic: c.Topic, callback: Callable, *, raw: bool = False, serialized: bool = False):
        """Subscribe `callback` to a data topic. raw: the recorder's way (CDR bytes; an error in the
        callback rejects that message). serialized: CDR bytes too (the decoders of
        humanoid_gait.nodes.codec read them without rclpy's message objects), with a stage's rules;
        the callback also takes message objects (tests feed those)."""
        if topic.in_loop and self.get_name() in topic.subscribers:
            self._lockstep_inputs.append(topic.name)
        sub = self.create_subscription(topic.msg_type, topic.name, self._guarded(topic.name, callback, raw),
                                       c.DATA_QOS, raw=raw or serialized)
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
    def lockstep_error(self, error: Exception, topic: str | None = None) -> None:
        self.lockstep_errors.append(str(error))
        self.reject(topic or self._current_topic, f"lockstep: {error}")

    # --- faults: rejected inputs, failures, the tick watchdog ------------------------------------------
    def _guarded(self, topic: str, callback: Callable, raw: bool = False) -> Callable:
        """The subscription callback: a BadMessage or LockstepError rejects the message (counted, logged,
        never acted on); any other error is a failure of this node (fault "failed", the run is ended),
        except for raw subscriptions (the recorder), where it only rejects that message."""
        if raw:
            accepted = self.accepted

            def on_raw(data) -> None:
                # the recorder's: no lockstep input, no watchdog; an error rejects this message only
                if self.failure:
                    return
                try:
                    callback(data)
                except Exception as error:
                    self._current_topic = topic
                    self.reject(topic, f"unreadable: {type(error).__name__}: {error}")
                    return
                accepted[topic] += 1
            return on_raw

        def on_message(msg) -> None:
            if self.failure:
                return
            before = self.rejected_total
            self._current_topic = topic
            try:
                callback(msg)
            except BadMessage as error:
                self.reject(topic, str(error))
                return
            except LockstepError as error:
                self.lockstep_error(error, topic)
                return
            except Exception as error:         # numerical failure in a stage, or a bug: end the run
                if raw:
                    self.reject(topic, f"unreadable: {type(error).__name__}: {error}")
                else:
                    self.fail(error)
                return
            if self.rejected_total == before:
                self.accepted[topic] += 1
                if self.watch_ticks and not self.reported:
                    self.progress()
        return on_message

    def reject(self, topic: str, reason: str) -> None:
        self.rejected[topic] += 1
        self.rejected_total += 1
        n = self.rejected_total
        text = f"{topic}: {reason}"
        if len(self.rejections) < MAX_LOGGED_REJECTIONS:
            self.rejections.append(text)
        if n <= MAX_LOGGED_REJECTIONS or n % 100 == 0:
            self.get_logger().error(f"rejected message #{n}: {text}")

    def fail(self, error: BaseException) -> None:
        """This node cannot go on: report it (fault "failed"); bringup ends the run."""
        from humanoid_gait.errors import GaitError
        import numpy as np
        numerical = isinstance(error, (GaitError, np.linalg.LinAlgError, FloatingPointError))
        text, tick = str(error), self.failing_tick()
        if not numerical:
            self.failure = f"internal error at tick {tick}: {type(error).__name__}: {text}"
        elif text.startswith("tick "):                     # NumericalFailure names tick and phase
            self.failure = f"numerical failure: {text}"
        else:
            self.failure = f"numerical failure at tick {tick}: {text}"
        self.get_logger().error(f"{self.failure}" + ("" if numerical else "\n" + traceback.format_exc()))
        self.stop_watchdog()
        self.publish_fault("failed", message=self.failure)

    def publish_fault(self, kind: str, **body) -> None:
        msg = {"node": self.get_name(), "pid": os.getpid(), "kind": kind, "tick": self.waiting_tick(), **body}
        self._fault_pub.publish(c.CONTROL_TYPE(data=json.dumps(msg)))

    def failing_tick(self) -> int:
        """The tick this node was working on when a callback failed."""
        return self.waiting_tick()

    def waiting_tick(self) -> int:
        """The tick this node is collecting inputs for."""
        inputs = getattr(self, "inputs", None)
        return int(getattr(inputs, "next_tick", 0))

    def missing_inputs(self) -> list[str]:
        """The lockstep inputs not yet in for the tick being collected: those accepted fewer times than
        the others (one message per tick each); all of them when the last tick is complete."""
        if not self._lockstep_inputs:
            return []
        counts = {t: self.accepted[t] for t in self._lockstep_inputs}
        low = min(counts.values())
        return [t for t, n in counts.items() if n == low]

    def start_watchdog(self) -> None:
        self._last_progress = time.monotonic()
        if self._watch_timer is None:
            period = min(0.25, self.tick_timeout / 4)
            self._watch_timer = self.create_timer(period, self._check_stall, clock=wall_clock())

    def stop_watchdog(self) -> None:
        if self._watch_timer is not None:
            self.destroy_timer(self._watch_timer)
            self._watch_timer = None

    def progress(self) -> None:
        """An input of the current tick arrived (or a tick started): the watchdog starts over."""
        if self._watch_timer is None:
            self.start_watchdog()
        self._last_progress = time.monotonic()
        if self._stalled:
            self._stalled = False
            self.publish_fault("resumed")
            self.get_logger().warning("input arrived after all: resumed")

    def _check_stall(self) -> None:
        waited = time.monotonic() - self._last_progress
        if self._stalled or self.reported or waited <= self.tick_timeout:
            return
        missing = self.missing_inputs()
        if not missing:
            return
        self._stalled = True
        publishers = sorted({c.TOPIC[t].publisher for t in missing if t in c.TOPIC})
        self.get_logger().error(f"no {', '.join(missing)} for tick {self.waiting_tick()} within "
                                f"{self.tick_timeout:g} s (from {', '.join(publishers)})")
        self.publish_fault("stalled", waiting_for=missing, publishers=publishers, waited_s=round(waited, 3))

    def _on_stop_request(self, msg) -> None:
        body = json.loads(msg.data)
        if body.get("abort"):
            self.stop_watchdog()
            self.on_abort(body)

    def on_abort(self, body: dict) -> None:
        """Hook: bringup ends the run after a fault; report what was published so far."""
        if not self.reported:
            self.report(aborted=body.get("reason", "aborted"))
    # --- end faults ---------------------------------------------------------------------------------------

    def report(self, **extra) -> dict:
        body = {"node": self.get_name(), "pid": os.getpid(), "published": dict(self.published),
                "lockstep_errors": self.lockstep_errors,
                "rejected": dict(self.rejected), "rejections": self.rejections,    # faults
                "failure": self.failure, "nice": os.getpriority(os.PRIO_PROCESS, 0),
                "sched": scheduling_policy(), **extra}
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
        self.watch_ticks = True       # faults: a stage waiting tick_timeout for an input reports a stall
        self.report_sub = self.create_subscription(c.CONTROL_TYPE, c.REPORT, self._on_report, c.LATCHED_QOS)

    def _on_report(self, msg) -> None:
        body = json.loads(msg.data)
        if body.get("node") == c.PLANT and not self.reported:
            self.stop_watchdog()
            self.report(ticks=self.ticks_done())

    def on_abort(self, body: dict) -> None:
        if not self.reported:
            self.report(ticks=self.ticks_done(), aborted=body.get("reason", "aborted"))

    def failing_tick(self) -> int:
        # a stage computes tick k once its inputs are complete, and the buffer then already waits for k + 1
        return max(self.waiting_tick() - 1, 0)

    # --- lockstep inputs: a subclass sets self.inputs = TickInputs([...]) and defines on_tick ----
    inputs: "TickInputs | None" = None

    def offer(self, tick: int, name: str, value) -> None:
        """Hold one input of `tick`; once every input of the tick is in, act on it exactly once."""
        try:
            ready = self.inputs.put(tick, name, value)
        except LockstepError as error:
            self.lockstep_error(error)
            return
        if ready is not None:
            self.on_tick(tick, ready)

    def on_tick(self, tick: int, ready: dict) -> None:
        raise NotImplementedError

    # the inputs several stages share (each a subscription callback; checked: BadMessage is rejected)
    def on_phase_input(self, msg) -> None:
        """/gait/phase -> input "phase" (the phase id)."""
        tick, _, phase = codec.decode_phase(msg)
        self.offer(tick, "phase", phase)

    def on_joints_input(self, msg) -> None:
        """/joint_states -> input "joints" ((q, qd)); needs self.joints_in, a codec.JointStateCodec."""
        tick, q, qd = self.joints_in.decode(msg)
        self.offer(tick, "joints", (q, qd))

    def ticks_done(self) -> int:
        return self.inputs.next_tick if self.inputs is not None else 0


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


def freeze_heap() -> None:
    """Once a process is set up: collect, then move every object alive into the collector's
    permanent generation (gc.freeze), so the full collections of the run walk only what the run
    allocates, not the ~10^5 objects of numpy, scipy and rclpy (a pause of several ms each)."""
    import gc
    gc.collect()
    gc.freeze()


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
        try:
            node = node_factory()
        except (ValueError, RuntimeError) as error:   # faults: ConfigError, StartPostureError, ... in one line
            import sys
            from humanoid_gait.errors import GaitError
            from humanoid_gait.config import ConfigError
            if not isinstance(error, (ValueError, ConfigError, GaitError)):
                raise
            print(f"configuration error: {error}", file=sys.stderr, flush=True)
            return 2
        executor = make_executor()
        executor.add_node(node)
        freeze_heap()
        from humanoid_gait.realtime import take_priority_from_env
        take_priority_from_env()          # a loop node of a tuned bringup: SCHED_FIFO, now it is set up
        spin_until(executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        if node is not None:
            node.close()
            node.destroy_node()
        rclpy.try_shutdown()
    return 0
