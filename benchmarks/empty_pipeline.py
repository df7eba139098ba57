"""The empty pipeline: the graph's nodes, topics, message types and lockstep hops with no computation,
the middleware floor the graph's tick rate is compared with. Its own processes:

    python -m benchmarks.empty_pipeline ROLE --ticks N --tick-period DT [--typed] [--result JSON]

ROLE is a node of the graph, the recorder, or `all` (one process, one executor: the composed floor).
The wiring is derived from the graph's topic table (humanoid_gait.nodes.contract.TOPICS): a stage acts
on tick k once every input of tick k is in and publishes its outputs; the plant publishes in three
steps of its tick (see `plant_step_of`). The messages carry a representative payload (a vector of
the 12 joints) rather than each topic's own layout: at these sizes the cost per message is rclpy's
and the middleware's, not the bytes'.
"""
from __future__ import annotations

import argparse
import array
import json
import os
import struct
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.serialization import serialize_message
from rclpy.signals import SignalHandlerOptions
from std_msgs.msg import MultiArrayDimension, String

from humanoid_gait.nodes.process import make_executor
from humanoid_gait.nodes.contract import TOPICS
from humanoid_gait.realtime import take_priority_from_env

from .common import NS_PER_S, json_safe

RECORDER = "recorder"                 # the floor's recorder: counts every data topic, writes nothing
PAYLOAD = 12                          # float64 values per array, joints per JointState
JOINT_FIELDS = ("position", "velocity")
KINDS = {"Clock": "clock", "Float64MultiArray": "array", "JointState": "joint_state", "WrenchStamped": "wrench"}
READY = "/bench_empty/ready"
DONE = "/bench_empty/done"
REPORT = "/bench_empty/report"
DRAIN_TIMEOUT = 10.0


@dataclass(frozen=True)
class EmptyTopic:
    name: str
    msg_type: type
    kind: str                          # KINDS: how the tick is stamped into the message
    publisher: str
    subscribers: tuple[str, ...]
    plant_step: str | None             # the plant's outputs: "start", "phase" or "torques"


def stage_roles(topics=TOPICS) -> tuple[str, ...]:
    """The graph's stages (every publisher of a data topic), the plant (the publisher of the clock)
    first."""
    roles = tuple(dict.fromkeys(t.publisher for t in topics))
    plant = next(t.publisher for t in topics if t.msg_type.__name__ == "Clock")
    return (plant,) + tuple(r for r in roles if r != plant)


def plant_inputs(topics=TOPICS) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """The plant's inputs in the order of its tick: (the first ones: their publishers wait for no other
    input of the plant, i.e. the phase; the last ones, i.e. the torques)."""
    plant = stage_roles(topics)[0]
    inputs = [t for t in topics if plant in t.subscribers]
    names = {t.name for t in inputs}
    waits = {t.name: any(u.name in names for u in topics if t.publisher in u.subscribers) for t in inputs}
    first = tuple(t.name for t in inputs if not waits[t.name])
    last = tuple(t.name for t in inputs if waits[t.name])
    if not first or not last:
        raise ValueError(f"the empty plant expects inputs in two steps (phase, then torques), got {sorted(names)}")
    return first, last


def plant_step_of(topic, topics=TOPICS) -> str:
    """When the plant publishes `topic` in its tick: at the start (the clock, and what the publishers
    of its first inputs read), once the first inputs are in ("phase": the rest of the loop's inputs),
    or once the last are in ("torques": the outputs no stage waits for)."""
    first_publishers = {t.publisher for t in topics if t.name in plant_inputs(topics)[0]}
    if topic.msg_type.__name__ == "Clock" or set(topic.subscribers) & first_publishers:
        return "start"
    return "phase" if topic.in_loop else "torques"


def empty_topics(topics=TOPICS) -> tuple[EmptyTopic, ...]:
    plant = stage_roles(topics)[0]
    out = []
    for t in topics:
        kind = KINDS.get(t.msg_type.__name__)
        if kind is None:
            raise ValueError(f"{t.name}: the empty pipeline cannot stamp a {t.msg_type.__name__}")
        out.append(EmptyTopic(t.name, t.msg_type, kind, t.publisher, tuple(t.subscribers),
                              plant_step_of(t, topics) if t.publisher == plant else None))
    return tuple(out)


EMPTY_TOPICS = empty_topics()
STAGE_ROLES = stage_roles()
PLANT = STAGE_ROLES[0]
FIRST_INPUTS, LAST_INPUTS = plant_inputs()
EMPTY_ROLES = STAGE_ROLES + (RECORDER,)


def wrench_feet(tick: int) -> tuple[str, ...]:
    """Feet whose ground wrench the empty plant publishes at `tick`: like a gait with 40 % double
    support (both feet) and single support alternating (one foot)."""
    if tick % 5 < 2:
        return ("left", "right")
    return ("left",) if (tick // 5) % 2 == 0 else ("right",)


def toe_sides(tick: int) -> tuple[str, ...]:
    """The pivoting toe whose joint wrench the empty plant publishes (double-support ticks)."""
    if tick % 5 < 2:
        return ("right",) if (tick // 5) % 2 == 0 else ("left",)
    return ()


def published_at(topic: str, tick: int) -> bool:
    """Whether the empty plant publishes `topic` at `tick` (the per-contact topics only sometimes)."""
    if topic.startswith("/plant/ground_wrench/"):
        return topic.rsplit("/", 1)[1] in wrench_feet(tick)
    if topic.startswith("/plant/joint_wrench/") and topic.endswith("_toe"):
        return topic.rsplit("/", 1)[1][:-len("_toe")] in toe_sides(tick)
    return True


def expected_counts(ticks: int) -> dict[str, int]:
    return {t.name: sum(published_at(t.name, k) for k in range(ticks)) for t in EMPTY_TOPICS}


def recorder_nice() -> int:
    """The niceness bringup gives the recorder's process (its `nice` in config/nodes.yaml)."""
    # only the recorder's process loads bringup (the other floor processes stay an rclpy node)
    from humanoid_gait.run_plan import config_dir, read_parameter_file
    return int(read_parameter_file(config_dir() / "nodes.yaml", "recorder").get("nice", 0))


class EmptyPipeline:
    """The nodes of one empty-pipeline process and their shared end condition."""

    def __init__(self, ticks: int, roles, startup_timeout: float, tick_period: float, typed: bool = False):
        self.ticks = ticks
        self.typed = typed              # stages publish and take rclpy message objects (else CDR bytes)
        self.period_ns = int(round(tick_period * NS_PER_S))
        self.tick_period = tick_period
        self.roles = tuple(roles)
        self.deadline = time.monotonic() + startup_timeout + ticks / 20.0 + 20.0
        self.data_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.latched_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                      reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.done = rclpy.task.Future()
        self.results: dict[str, dict] = {}
        self.nodes = [EmptyNode(role, self) for role in reversed(self.roles)]

    @staticmethod
    def steady() -> Clock:
        return Clock(clock_type=ClockType.STEADY_TIME)

    def finish(self, role: str, **result) -> None:
        self.results.setdefault(role, {}).update(result)
        self.results[role]["finished"] = True
        if all(self.results.get(r, {}).get("finished") for r in self.roles) and not self.done.done():
            self.done.set_result(True)

    def watchdog(self) -> None:
        if time.monotonic() > self.deadline and not self.done.done():
            for node in self.nodes:
                if not self.results.get(node.role, {}).get("finished"):
                    self.results.setdefault(node.role, {})["failure"] = (
                        f"deadline passed before the run ended ({node.state()})")
            self.done.set_result(False)


class EmptyNode:
    """One node of the empty pipeline: the graph's topics for its role, the same lockstep rule (act on
    tick k once every input of tick k is in), no computation: outputs are pre-built messages whose
    tick (header stamp, or data[0:2] = (tick, t) of an array) is overwritten.

    The graph's stages publish serialized CDR and read raw subscriptions (humanoid_gait.nodes.cdr), so
    the strict floor does the same: each topic's message is serialized once by rclpy at set-up, and a
    tick only patches its tick into the bytes and reads it back. The typed kind patches the tick into
    one message object per topic and lets rclpy serialise and deserialise it."""

    _F64X2 = struct.Struct("<dd")
    _STAMP = struct.Struct("<iI")
    _STAMP_AT = 4                      # the header stamp, right after the CDR encapsulation

    def __init__(self, role: str, pipe: EmptyPipeline):
        self.role, self.pipe = role, pipe
        self.node = rclpy.create_node(
            f"empty_{role}", start_parameter_services=False, enable_rosout=False,
            parameter_overrides=[Parameter("use_sim_time", value=role != PLANT),
                                 Parameter("start_type_description_service", value=False)])
        self.period_ns = pipe.period_ns
        self.links: list = []
        self.pubs: dict[str, tuple] = {}
        self.ready_pub = self.node.create_publisher(String, READY, pipe.latched_qos)
        self.node.create_timer(1.0, pipe.watchdog, clock=pipe.steady())
        if role == RECORDER:
            self._setup_recorder()
        else:
            self._setup_stage()
        self.node.create_subscription(String, REPORT, self._on_report, pipe.latched_qos)
        self.link_timer = self.node.create_timer(0.02, self._check_links, clock=pipe.steady())

    # --- messages -----------------------------------------------------------------------------
    def _message(self, topic: EmptyTopic):
        """(template, where the tick sits): the message object (typed, None) or its CDR bytes and the
        byte offset of its tick (float64 data[0] of an array, the header stamp otherwise)."""
        msg = self._template(topic)
        if self.pipe.typed:
            return msg, None
        data = serialize_message(msg)
        if topic.kind == "array":
            return data, len(data) - 8 * (2 + PAYLOAD)          # where data[0] sits
        return data, self._STAMP_AT

    @staticmethod
    def _template(topic: EmptyTopic):
        """The message a stage publishes (its tick patched in per tick)."""
        msg = topic.msg_type()
        if topic.kind == "array":
            msg.layout.dim = [MultiArrayDimension(label=",".join(f"v{i}" for i in range(PAYLOAD)),
                                                  size=PAYLOAD, stride=PAYLOAD)]
            msg.layout.data_offset = 2
            msg.data = array.array("d", bytes(8 * (2 + PAYLOAD)))
        elif topic.kind == "joint_state":
            msg.name = [f"theta{k}" for k in range(2, 2 + PAYLOAD)]
            for field in JOINT_FIELDS:
                setattr(msg, field, array.array("d", bytes(8 * PAYLOAD)))
        return msg

    def stamp(self, kind: str, template, tick: int):
        """The message of `tick`: the template object with the tick in (typed) or its bytes patched."""
        if self.pipe.typed:
            msg = template[0]
            if kind == "array":
                msg.data[0] = float(tick)
                msg.data[1] = tick * self.pipe.tick_period
                return msg
            stamp = msg.clock if kind == "clock" else msg.header.stamp
            stamp.sec, stamp.nanosec = divmod(tick * self.period_ns, NS_PER_S)
            return msg
        data, at = template
        if kind == "array":
            return b"".join((data[:at], self._F64X2.pack(float(tick), tick * self.pipe.tick_period),
                             data[at + 16:]))
        return b"".join((data[:at], self._STAMP.pack(*divmod(tick * self.period_ns, NS_PER_S)), data[at + 8:]))

    def tick_of(self, kind: str, msg, at: int = _STAMP_AT) -> int:
        """The tick a received message (object or CDR bytes with the tick at byte `at`) carries."""
        if self.pipe.typed:
            if kind == "array":
                return int(msg.data[0])
            stamp = msg.clock if kind == "clock" else msg.header.stamp
            return (stamp.sec * NS_PER_S + stamp.nanosec) // self.period_ns
        if kind == "array":
            return int(struct.unpack_from("<d", msg, at)[0])
        sec, nanosec = self._STAMP.unpack_from(msg, self._STAMP_AT)
        return (sec * NS_PER_S + nanosec) // self.period_ns

    def _publish(self, topic: str, tick: int) -> None:
        pub, kind, template = self.pubs[topic]
        pub.publish(self.stamp(kind, template, tick))

    # --- wiring ---------------------------------------------------------------------------------
    def _setup_stage(self) -> None:
        node, qos = self.node, self.pipe.data_qos
        self.inputs = [t.name for t in EMPTY_TOPICS if self.role in t.subscribers]
        self.array_at: dict[str, int] = {}          # topic -> byte offset of its tick
        for t in EMPTY_TOPICS:
            if t.publisher == self.role:
                pub = node.create_publisher(t.msg_type, t.name, qos)
                self.pubs[t.name] = (pub, t.kind, self._message(t))
                if t.subscribers:
                    wanted = len(t.subscribers) + 1          # + the recorder
                    self.links.append((f"{t.name} -> {wanted} subscribers",
                                       lambda pub=pub, wanted=wanted: pub.get_subscription_count() >= wanted))
            if self.role in t.subscribers:
                self.array_at[t.name] = self._message(t)[1]
                sub = node.create_subscription(t.msg_type, t.name, self._on_input(t.name, t.kind), qos,
                                               raw=not self.pipe.typed)
                self.links.append((f"{t.name} <- publisher", lambda sub=sub: sub.get_publisher_count() >= 1))
        self.outputs = {step: [t.name for t in EMPTY_TOPICS if t.publisher == self.role and t.plant_step == step]
                        for step in ("start", "phase", "torques", None)}
        self.pending: dict[int, int] = {}
        self.tick = 0
        if self.role == PLANT:
            self.waiting_for = set(EMPTY_ROLES) - {PLANT}
            node.create_subscription(String, READY, self._on_ready, self.pipe.latched_qos)
            self.done_pub = node.create_publisher(String, DONE, self.pipe.latched_qos)
            self.links_ok = False
            self.started = False
            # the floor is derived from the graph's topic table, so it matches it by construction
            self.pipe.results.setdefault(PLANT, {}).update(topology_matches_contract=True, topology_note="")

    def _setup_recorder(self) -> None:
        self.counts = dict.fromkeys((t.name for t in EMPTY_TOPICS), 0)
        self.bytes = 0
        self.expected = expected_counts(self.pipe.ticks)
        self.drain_timer = None
        for t in EMPTY_TOPICS:
            sub = self.node.create_subscription(t.msg_type, t.name, self._on_raw(t.name), self.pipe.data_qos,
                                                raw=True)
            self.links.append((f"{t.name} <- publisher", lambda sub=sub: sub.get_publisher_count() >= 1))
        self.node.create_subscription(String, DONE, self._on_done, self.pipe.latched_qos)
        self.report_pub = self.node.create_publisher(String, REPORT, self.pipe.latched_qos)

    def _check_links(self) -> None:
        if self.link_timer is None or self.missing_links():
            return
        self.node.destroy_timer(self.link_timer)
        self.link_timer = None
        self.ready_pub.publish(String(data=json.dumps({"role": self.role, "pid": os.getpid()})))
        if self.role == PLANT:
            self.links_ok = True
            self._maybe_start()

    def missing_links(self) -> list[str]:
        return [label for label, matched in self.links if not matched()]

    def state(self) -> str:
        """What this node still waits for (for a failure message)."""
        if self.link_timer is not None:
            return f"links not matched: {self.missing_links()}"
        if self.role == PLANT and not self.started:
            return f"waiting for ready from {sorted(self.waiting_for)}"
        if self.role == RECORDER:
            return "recording"
        if self.role == PLANT:
            return f"at tick {self.tick}"
        return f"inputs pending {dict(list(self.pending.items())[:4])} of {len(self.inputs)}"

    # --- the lockstep -------------------------------------------------------------------------
    def _on_ready(self, msg) -> None:
        self.waiting_for.discard(json.loads(msg.data).get("role"))
        self._maybe_start()

    def _maybe_start(self) -> None:
        if self.started or self.waiting_for or not self.links_ok:
            return
        self.started = True
        self.first_tick_monotonic = time.monotonic()
        self.wall_start = time.perf_counter()
        self._start_tick()

    def _start_tick(self) -> None:
        for topic in self.outputs["start"]:
            self._publish(topic, self.tick)

    def _on_input(self, name: str, kind: str):
        at = self.array_at[name]
        if self.role == PLANT:
            if name in FIRST_INPUTS:
                def on_phase(msg) -> None:
                    tick = self.tick_of(kind, msg, at)
                    for topic in self.outputs["phase"]:
                        self._publish(topic, tick)
                return on_phase

            def on_torques(msg) -> None:
                tick = self.tick_of(kind, msg, at)
                got = self.pending.get(tick, 0) + 1          # every last input of the tick (torques, check)
                if got < len(LAST_INPUTS):
                    self.pending[tick] = got
                    return
                self.pending.pop(tick, None)
                for topic in self.outputs["torques"]:
                    if published_at(topic, tick):
                        self._publish(topic, tick)
                self.tick = tick + 1
                if self.tick < self.pipe.ticks:
                    self._start_tick()
                else:
                    self._end_run()
            return on_torques
        needed = len(self.inputs)

        def on_input(msg) -> None:
            tick = self.tick_of(kind, msg, at)
            got = self.pending.get(tick, 0) + 1
            if got < needed:
                self.pending[tick] = got
                return
            self.pending.pop(tick, None)
            for topic in self.outputs[None]:
                self._publish(topic, tick)
        return on_input

    def _end_run(self) -> None:
        wall = time.perf_counter() - self.wall_start
        body = {"ticks": self.tick, "wall_s": wall, "ticks_per_s": self.tick / wall if wall > 0 else None,
                "first_tick_monotonic": self.first_tick_monotonic}
        self.pipe.results.setdefault(PLANT, {}).update(body)
        self.done_pub.publish(String(data=json.dumps(body)))

    # --- recorder ----------------------------------------------------------------------------
    def _on_raw(self, name: str):
        counts = self.counts

        def on_message(data: bytes) -> None:
            counts[name] += 1
            self.bytes += len(data)
        return on_message

    def _on_done(self, _msg) -> None:
        if self.drain_timer is None:
            self.drain_until = time.monotonic() + DRAIN_TIMEOUT
            self.drain_timer = self.node.create_timer(0.02, self._drain, clock=self.pipe.steady())
            self._drain()

    def _drain(self) -> None:
        missing = {t: n - self.counts[t] for t, n in self.expected.items() if self.counts[t] < n}
        if missing and time.monotonic() < self.drain_until:
            return
        if self.drain_timer is not None:
            self.node.destroy_timer(self.drain_timer)
        body = {"recorded": dict(self.counts), "bytes": self.bytes, "missing": missing}
        self.pipe.results.setdefault(RECORDER, {}).update(body)
        self.report_pub.publish(String(data=json.dumps(body)))

    def _on_report(self, _msg) -> None:
        self.pipe.finish(self.role)


def run_empty_node(role: str, ticks: int, tick_period: float, result_path: str | None, startup_timeout: float,
                   typed: bool = False) -> int:
    roles = EMPTY_ROLES if role == "all" else (role,)
    if any(r not in EMPTY_ROLES for r in roles):
        print(f"unknown role {role!r}; expected one of {EMPTY_ROLES} or 'all'", file=sys.stderr)
        return 2
    if role == RECORDER:
        os.nice(recorder_nice())           # as the graph's recorder process (config/nodes.yaml)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    pipe = EmptyPipeline(ticks, roles, startup_timeout, tick_period, typed)
    executor = make_executor()
    for n in pipe.nodes:
        executor.add_node(n.node)
    take_priority_from_env()
    try:
        # a finite timeout: this rclpy's EventsExecutor fires no timers in spin() or in
        # spin_until_future_complete() without one
        while not pipe.done.done():
            executor.spin_until_future_complete(pipe.done, timeout_sec=1.0)
    except KeyboardInterrupt:
        for r in roles:
            pipe.results.setdefault(r, {}).setdefault("failure", "interrupted")
    if result_path:
        Path(result_path).write_text(json.dumps({"pid": os.getpid(), "roles": json_safe(pipe.results)}))
    for n in pipe.nodes:
        executor.remove_node(n.node)
        n.node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown()
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.empty_pipeline",
                                description="one process of the empty pipeline (started by the bench)")
    p.add_argument("role", help=f"one of {', '.join(EMPTY_ROLES)}, or all")
    p.add_argument("--ticks", type=int, default=100, help="ticks to run")
    p.add_argument("--tick-period", type=float, required=True, help="s per tick (the core's simulation.dt)")
    p.add_argument("--typed", action="store_true", help="publish and take rclpy message objects, not CDR")
    p.add_argument("--result", default=None, help="JSON file of the results")
    p.add_argument("--startup-timeout", type=float, default=60.0, help="wall s for the pipeline to come up")
    a = p.parse_args(argv)
    return run_empty_node(a.role, a.ticks, a.tick_period, a.result, a.startup_timeout, a.typed)


if __name__ == "__main__":
    sys.exit(main())
