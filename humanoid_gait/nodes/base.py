"""What every node of the graph shares, composed from small pieces: its parameters
(humanoid_gait.nodes.parameters), the ready/report handshake (handshake), rejected inputs and failures
(faults), the tick watchdog (watchdog), the lockstep input buffer of a stage (lockstep), counted,
checked publishers, and the run key's signatures on every message in and out (auth: a node built on
these classes takes the key from the environment bringup sets, see docs/security.md). The process
entry point is humanoid_gait.nodes.process. No physics here."""
from __future__ import annotations

import os
import traceback
import weakref
from collections import Counter
from typing import Any, Callable

from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.serialization import deserialize_message, serialize_message

from humanoid_gait.realtime import policy as scheduling_policy

from . import auth, codec
from . import contract as c
from .codec import BadMessage, check_finite_output, check_finite_values
from .faults import FAULT, InputCounts, describe_failure
from .handshake import Handshake
from .lockstep import LockstepError, TickInputs
from .parameters import core_overrides, declare_node_parameters, load_core_config
from .process import freeze_heap, make_executor, run_node, spin_until, wall_clock
from .watchdog import TickWatchdog

# the names the node modules (and the tools running nodes) take from here
__all__ = ["GraphNode", "StageNode", "LockstepError", "TickInputs", "run_node", "wall_clock", "make_executor",
           "spin_until", "freeze_heap"]


class GraphNode(Node):
    """A node of the humanoid_gait graph (one per stage, plus the recorder and the visualizer).

    parameters: None for a node process (the command line's and the parameter files' overrides), else
    the parameters of a node composed into this process."""

    _alive: "weakref.WeakSet[GraphNode]" = weakref.WeakSet()
    # the ROS arguments (after --ros-args: namespace, remaps) of the nodes composed into this process;
    # a node process takes its own from its command line
    composed_ros_arguments: list[str] = []

    @classmethod
    def nodes_in_process(cls) -> int:
        """How many graph nodes this process holds (1 per process; all of them composed)."""
        return len(cls._alive)

    def destroy_node(self):
        GraphNode._alive.discard(self)
        return super().destroy_node()

    def __init__(self, name: str, parameters: dict[str, Any] | None = None, *,
                 sim_time_default: bool = True):
        in_process = parameters is not None
        overrides = {"start_type_description_service": False, **(parameters or {})}
        super().__init__(
            name,
            parameter_overrides=[Parameter(k, value=v) for k, v in overrides.items()],
            use_global_arguments=not in_process,
            cli_args=["--ros-args", *GraphNode.composed_ros_arguments] if in_process else None,
            allow_undeclared_parameters=True,
            automatically_declare_parameters_from_overrides=True,   # the core keys among them
            start_parameter_services=False,
            enable_rosout=False,
        )
        declare_node_parameters(self, sim_time_default)
        if not in_process and self.param("nice"):
            os.nice(int(self.param("nice")))
        # the tick period is the core's simulation.dt (sim time of tick k = k * dt)
        self.tick_clock = c.TickClock(self.core_config()["simulation"]["dt"])
        self.run_key = auth.run_key()
        self.signer = auth.ControlSigner(self.run_key, name)
        self.ignored = auth.Ignored(self.get_logger().warning)    # messages not of the run
        self._data_signers: dict[str, auth.DataSigner] = {}
        self.published: Counter = Counter()
        self.lockstep_errors: list[str] = []
        self.input_counts = InputCounts(self.get_logger())
        self.failure = ""                      # why this node could not go on ("" = fine)
        self.watch_ticks = False               # arm the tick watchdog on the first accepted input
        self.tick_timeout = float(self.param("tick_timeout"))
        self.watchdog = TickWatchdog(self, self.tick_timeout)
        self._lockstep_inputs: list[str] = []
        self._current_topic = "?"
        self._fault_pub = self.create_publisher(c.CONTROL_TYPE, FAULT, c.LATCHED_QOS)
        self.add_control_input(c.STOP, self._on_stop_request)
        self.reported = False
        self._data_pubs: dict[str, Any] = {}
        self.handshake = Handshake(self, on_ready=lambda: self.on_links_ready())
        self._link_checks = self.handshake.links          # the node modules add their own checks here
        GraphNode._alive.add(self)

    # what the reports count (the lists and counters live in self.input_counts)
    @property
    def rejected(self) -> Counter:
        """Rejected input messages per topic."""
        return self.input_counts.rejected

    @property
    def rejected_total(self) -> int:
        return self.input_counts.total

    @property
    def rejections(self) -> list[str]:
        """The reasons of the first rejected messages."""
        return self.input_counts.reasons

    @property
    def accepted(self) -> Counter:
        """Input messages acted on, per topic."""
        return self.input_counts.accepted

    # --- parameters -------------------------------------------------------------------------------
    def param(self, name: str) -> Any:
        return self.get_parameter(name).value

    def core_overrides(self) -> dict[str, Any]:
        """Every parameter that is neither the node's nor ROS's own: a dotted core config key."""
        return core_overrides(self)

    def core_config(self):
        return load_core_config(self, self.core_overrides())

    # --- wiring -----------------------------------------------------------------------------------
    def expected_subscribers(self, topic: c.Topic) -> int:
        return len(topic.subscribers) + (1 if self.param("expect_recorder") else 0)

    def publish_data(self, topic: str, msg) -> None:
        check_finite_output(topic, msg)        # never pass a NaN/Inf on (NumericalFailure)
        self.publish_signed(topic, serialize_message(msg))

    def publish_cdr(self, topic: str, encoded) -> None:
        """Publish a serialized message: `encoded` = (CDR bytes, the values they carry) as an
        encoder's cdr() returns it. The same checks as publish_data, without rclpy's conversion."""
        data, values = encoded
        check_finite_values(topic, values)     # never pass a NaN/Inf on (NumericalFailure)
        self.publish_signed(topic, data)

    def publish_signed(self, topic: str, data: bytes) -> None:
        """Publish serialized CDR with the run's MAC trailer (unsigned topics: as it is)."""
        signer = self._data_signers.get(topic)
        self._data_pubs[topic].publish(signer.sign(data) if signer is not None else data)
        self.published[topic] += 1

    def add_output(self, topic: c.Topic):
        pub = self.create_publisher(topic.msg_type, c.ros_name(topic.name), c.DATA_QOS)
        self._data_pubs[topic.name] = pub
        if topic.signed:
            self._data_signers[topic.name] = auth.DataSigner(self.run_key, topic.name)
        self.published[topic.name] += 0
        wanted = self.expected_subscribers(topic) if topic.in_loop else 0
        if wanted:
            self.add_link_check(f"{topic.name} -> {wanted} subscribers",
                                lambda: pub.get_subscription_count() >= wanted)
        return pub

    def add_input(self, topic: c.Topic, callback: Callable, *, raw: bool = False, serialized: bool = False):
        """Subscribe `callback` to a data topic. raw: the recorder's way (CDR bytes; an error in the
        callback rejects that message). serialized: CDR bytes too (the decoders of
        humanoid_gait.nodes.codec read them without rclpy's message objects), with a stage's rules;
        the callback also takes message objects (tests feed those). Neither: message objects.
        A message without the run's valid MAC trailer never reaches `callback` (counted in
        self.ignored); the callback gets the CDR without the trailer."""
        if topic.in_loop and self.get_name() in topic.subscribers:
            self._lockstep_inputs.append(topic.name)
        guarded = self._guarded_raw(topic.name, callback) if raw else self._guarded(topic.name, callback)
        inbox = auth.DataInbox(self.run_key, topic.name) if topic.signed else None
        message_type = None if raw or serialized else topic.msg_type

        def on_data(data) -> None:
            if inbox is not None:
                try:
                    data = inbox.open(data)
                except auth.AuthError as error:
                    self.ignored.add(topic.name, error)
                    return
            if message_type is not None:
                try:
                    data = deserialize_message(data, message_type)
                except Exception as error:
                    self.reject(topic.name, f"unreadable: {type(error).__name__}: {error}")
                    return
            guarded(data)
        sub = self.create_subscription(topic.msg_type, c.ros_name(topic.name), on_data, c.DATA_QOS, raw=True)
        self.add_link_check(f"{topic.name} <- publisher", lambda: sub.get_publisher_count() >= 1)
        return sub

    # --- the start handshake ----------------------------------------------------------------------
    def add_link_check(self, label: str, matched: Callable[[], bool]) -> None:
        """One more condition for ready: `matched()` must hold (`label` names it while it does not)."""
        self.handshake.add_link(label, matched)

    def start_link_check(self) -> None:
        """Poll until every link of this node is matched at both of its ends, then announce ready."""
        self.handshake.start()

    def missing_links(self) -> list[str]:
        return self.handshake.missing()

    def on_links_ready(self) -> None:
        """Hook: all links of this node are matched."""

    # --- control messages (signed JSON on the handshake topics) -------------------------------------
    def add_control_input(self, topic: str, callback: Callable[[dict], None], qos=None):
        """Subscribe `callback(body)` to a handshake topic: only messages of the run, once each, reach
        it; an unsigned, forged, replayed or malformed one, or one the callback cannot use, is ignored
        (counted, logged) and never stops the node."""
        return self.create_subscription(c.CONTROL_TYPE, topic,
                                        control_callback(self.run_key, topic, callback, self.ignored),
                                        qos or c.LATCHED_QOS)

    def publish_control(self, publisher, topic: str, body: dict) -> None:
        publisher.publish(c.CONTROL_TYPE(data=self.signer.sign(topic, body)))

    # --- rejected inputs, failures ------------------------------------------------------------------
    def lockstep_error(self, error: Exception, topic: str | None = None) -> None:
        self.lockstep_errors.append(str(error))
        self.reject(topic or self._current_topic, f"lockstep: {error}")

    def _guarded_raw(self, topic: str, callback: Callable) -> Callable:
        """The recorder's subscription callback: no lockstep input, no watchdog; an error rejects this
        message only."""
        accepted = self.accepted

        def on_raw(data) -> None:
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

    def _guarded(self, topic: str, callback: Callable) -> Callable:
        """A stage's subscription callback: a BadMessage or LockstepError rejects the message (counted,
        logged, never acted on); any other error is a failure of this node (fault "failed", the run is
        ended)."""
        def on_message(msg) -> None:
            if self.failure or self.reported:
                # after its report a node acts on nothing: an input still in flight (a stop cuts a tick
                # short) must not make it publish beyond the counts it reported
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
                self.fail(error)
                return
            if self.rejected_total == before:
                self.accepted[topic] += 1
                if self.watch_ticks and not self.reported:
                    self.progress()
        return on_message

    def reject(self, topic: str, reason: str) -> None:
        self.input_counts.reject(topic, reason)

    def fail(self, error: BaseException) -> None:
        """This node cannot go on: report it (fault "failed"); bringup ends the run."""
        self.failure, numerical = describe_failure(error, self.failing_tick())
        self.get_logger().error(f"{self.failure}" + ("" if numerical else "\n" + traceback.format_exc()))
        self.stop_watchdog()
        self.publish_fault("failed", message=self.failure)

    def publish_fault(self, kind: str, **body) -> None:
        msg = {"node": self.get_name(), "pid": os.getpid(), "kind": kind, "tick": self.waiting_tick(), **body}
        self.publish_control(self._fault_pub, FAULT, msg)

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

    # --- the tick watchdog --------------------------------------------------------------------------
    def start_watchdog(self) -> None:
        self.watchdog.start()

    def stop_watchdog(self) -> None:
        self.watchdog.stop()

    def progress(self) -> None:
        """An input of the current tick arrived (or a tick started): the watchdog starts over."""
        self.watchdog.progress()

    # --- the end ------------------------------------------------------------------------------------
    def _on_stop_request(self, body: dict) -> None:
        if body.get("abort"):
            self.stop_watchdog()
            self.on_abort(body)

    def on_abort(self, body: dict) -> None:
        """Hook: bringup ends the run after a fault; report what was published so far."""
        if not self.reported:
            self.report(aborted=body.get("reason", "aborted"))

    def report(self, **extra) -> dict:
        body = {"node": self.get_name(), "pid": os.getpid(), "published": dict(self.published),
                "lockstep_errors": self.lockstep_errors,
                "rejected": dict(self.rejected), "rejections": self.rejections,
                "failure": self.failure, "ignored": self.ignored.as_dict(),
                "nice": os.getpriority(os.PRIO_PROCESS, 0),
                "sched": scheduling_policy(), **extra}
        self.handshake.publish_report(body)
        self.reported = True
        return body

    def close(self) -> None:
        """Hook: release resources before the node is destroyed (the recorder finalises its bag)."""


def control_callback(key: bytes, topic: str, callback: Callable[[dict], None], ignored: auth.Ignored) -> Callable:
    """A std_msgs/String subscription callback handing `callback` the verified bodies (bringup's and
    the nodes' subscriptions to the handshake topics)."""
    inbox = auth.ControlInbox(key, topic)

    def on_control(msg) -> None:
        try:
            body = inbox.open(msg.data)
        except auth.AuthError as error:
            ignored.add(topic, error)
            return
        try:
            callback(body)
        except Exception as error:       # a signed body this receiver cannot use: never a crash
            ignored.add(topic, auth.AuthError(f"unusable: {type(error).__name__}: {error}",
                                              str(body.get("node", "?"))[:40]))
    return on_control


class StageNode(GraphNode):
    """A stage that computes one output set per tick from its lockstep inputs, then reports when the
    plant has reported the end of the run."""

    def __init__(self, name: str, parameters: dict[str, Any] | None = None):
        super().__init__(name, parameters)
        self.watch_ticks = True       # a stage waiting tick_timeout for an input reports a stall
        self.report_sub = self.add_control_input(c.REPORT, self._on_report)

    def _on_report(self, body: dict) -> None:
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
