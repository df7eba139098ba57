"""plant node: the core's plant (phase models, Newton-Euler dynamics, integration) on topics, and the
graph's clock. It owns the tick: it starts tick k, waits for the phase of tick k, then for the
torques of tick k, integrates to k + 1, and starts the next tick (at once, or on the wall-clock
beat when real_time is true).

Out (start of tick k):  /clock, /plant/pre_switch/phase, /plant/pre_switch/key_points
In:  /gait/phase        -> switch model (IK re-initialisation entering DS)
Out:                       /joint_states (q, qd), /plant/key_points
In:  /control/torques and /control/command_check (either order) -> step
Out (results of tick k): /plant/applied_effort, /plant/joint_accel, /plant/reactions,
                         /plant/loop_error, /plant/contract (the contract monitor, control/contract.py:
                         above simulation.contract_tolerance the run fails naming the law),
                         /plant/ground_wrench/{left,right} (feet in contact),
                         /plant/ground_cop, /plant/joint_wrench/<joint> (the joints of the phase:
                         hips, knees, ankles every tick, a toe in double support when it is welded),
                         /plant/joint_points (NaN rows for joints not in the phase)

Joint wrenches (StepOutput.joints): the wrench the proximal body exerts on the distal one, world axes,
the full moment (actuated and reaction components) about the joint point; frame_id is the joint's
name, a frame at the joint point (its row of /plant/joint_points) with the world's axes.
"""
from __future__ import annotations

import array
import os
import sys
import time

import numpy as np

from .. import topics as T
from ..bag import cdr
from ..control.contract import ContractMonitor
from ..control.registry import law_identity
from ..errors import ContactViolation, ContractViolation
from ..realtime import wait_until
from . import codec
from . import contract as c
from .base import GraphNode, LockstepError, run_node

_NAN3 = np.full(3, np.nan)
IDLE, WAIT_PHASE, WAIT_TORQUES, DONE = "idle", "wait_phase", "wait_torques", "done"
REAL_TIME_YIELDS = 3        # real time: sched_yield() calls right after /clock is published


class PlantNode(GraphNode):
    def __init__(self, parameters=None):
        # The plant is the clock source: it runs on its own tick counter, not on /clock.
        super().__init__(c.PLANT, parameters, sim_time_default=False)
        from humanoid_gait.dynamics.plant import PlantError
        from humanoid_gait.runner.run_rule import RunRule
        from humanoid_gait.sim import build_stage
        self.plant_error = PlantError
        cfg = self.core_config()
        self.plant = build_stage(cfg, "plant")
        law, interface = law_identity(self.param("controller") or None, cfg)
        self.contract = ContractMonitor(cfg["simulation"]["contract_tolerance"], law, interface)
        self.contract_out = codec.ArrayCodec(T.PLANT_CONTRACT.layout)
        self._tick_inputs: dict = {}       # torques and command check of the current tick
        self.real_time = bool(self.param("real_time"))
        self.status_every = max(int(self.param("status_every")), 1)

        self.phase_out = codec.ArrayCodec(T.PRE_SWITCH_PHASE.layout)
        self.points_out = codec.ArrayCodec(T.PRE_SWITCH_KEY_POINTS.layout)
        self.point_states_out = codec.ArrayCodec(T.KEY_POINT_STATES.layout)
        self.joint_out = codec.JointStateCodec(self.tick_clock)
        self.effort_out = codec.JointStateCodec(self.tick_clock)
        self.accel_out = codec.ArrayCodec(T.JOINT_ACCEL.layout)
        self.loop_error_out = codec.ArrayCodec(T.LOOP_ERROR.layout)
        self.cop_out = codec.ArrayCodec(T.GROUND_COP.layout)
        self.contact_out = codec.ArrayCodec(T.CONTACT.layout)
        self.reactions_out = codec.ArrayCodec(T.ArrayLayout((tuple(self.plant.reaction_labels),)))
        self.joint_points_out = codec.ArrayCodec(T.JOINT_POINTS.layout)
        # (name in the core's output, topic, serialized form) of each wrench, in the order of the CoP
        # and joint-point rows
        self._ground_topics = [(foot, topic.name, codec.wrench_layout(topic.frame_id, self.tick_clock))
                               for foot, topic in T.GROUND_WRENCH.items()]
        self._joint_topics = [(joint, topic.name, codec.wrench_layout(topic.frame_id, self.tick_clock))
                              for joint, topic in T.JOINT_WRENCH.items()]

        self.expect_visualizer = bool(self.param("expect_visualizer"))
        for topic in c.outputs_of(c.PLANT):
            pub = self.add_output(topic)
            if self.expect_visualizer and c.VISUALIZER in topic.observers:
                # the visualizer is no stage, but it should draw every tick: its subscription must be
                # matched at this end too before tick 0 (beside the stages' and the recorder's)
                wanted = len(topic.subscribers) + (1 if self.param("expect_recorder") else 0) + 1
                self._link_checks.append((f"{topic.name} -> {wanted} subscribers (with the visualizer)",
                                          lambda pub=pub, wanted=wanted: pub.get_subscription_count() >= wanted))
        for topic, handler in c.wired_inputs(c.PLANT, {T.GAIT_PHASE: self._on_phase, T.TORQUES: self._on_torques,
                                                       T.COMMAND_CHECK: self._on_command_check}):
            self.add_input(topic, handler, serialized=True)
        self.status_pub = self.create_publisher(c.CONTROL_TYPE, c.STATUS, c.LATCHED_QOS)
        self.add_control_input(c.READY, self._on_ready)
        self.add_control_input(c.STOP, self._on_stop)

        self.waiting_for = set(c.STAGE_NODES) | ({c.RECORDER} if self.param("expect_recorder") else set()) \
            | ({c.VISUALIZER} if self.expect_visualizer else set())
        self.state = IDLE
        self.started = False
        self.stop_reason = ""
        # when the run ends: the in-process runner's rule (cycles, seconds, max_ticks, stall limit)
        self.run_rule = RunRule(int(self.plant.phase), cycles=int(self.param("cycles")),
                                duration=float(self.param("seconds")), max_ticks=int(self.param("max_ticks")))
        self.phase_runs: list[list[int]] = []          # [phase, first tick] per phase entered
        self.deadline_misses = 0
        self.start_lateness = array.array("d")      # real time: tick start - its deadline [s]
        self.first_tick_s = None                     # real time: the unpaced first tick [s]
        self._yield_after_clock = False
        self.wall_start = self.wall_end = 0.0
        self.start_link_check()

    # --- start-up ---------------------------------------------------------------------------------
    def _on_ready(self, body: dict) -> None:
        self.waiting_for.discard(body.get("node"))
        self._maybe_start()

    def on_links_ready(self) -> None:
        self._maybe_start()

    def _maybe_start(self) -> None:
        if self.started or self.waiting_for:
            return
        self.started = True
        self.get_logger().info("all nodes ready: starting tick 0")
        self.wall_start = time.perf_counter()
        self.watch_ticks = True        # faults: from now on, tick_timeout without an input is a stall
        if self.real_time:
            # absolute schedule: tick k is due at wall_start + k * period, so an overrun is
            # caught up by the following ticks instead of shifting every later tick
            self._period_s = self.tick_clock.period_ns / c.NS_PER_S
            self._schedule = None          # (wall time, tick) the schedule counts from, set after the first tick
            # in its own process the plant waits for the phase right after starting a tick, which
            # frees the CPU at once; composed, the same thread goes on with the other nodes' work
            self._yield_after_clock = GraphNode.nodes_in_process() > 1
        self._start_tick()

    def _on_stop(self, body: dict) -> None:
        if body.get("abort"):
            return                      # faults: handled by on_abort (stop now, not at the boundary)
        if not self.stop_reason:
            self.stop_reason = str(body.get("reason", "stop requested"))
        if self.state == IDLE:
            self._finish()

    # --- faults -------------------------------------------------------------------------------------
    def on_abort(self, body: dict) -> None:
        """bringup ends the run after a fault elsewhere: stop now, even in the middle of a tick."""
        if not self.stop_reason:
            self.stop_reason = f"aborted: {body.get('reason', 'fault')}"
        self._finish()

    def _fail_run(self, error: Exception, kind: str = "numerical failure") -> None:
        """A failure of the core (NumericalFailure/PlantError or ContactViolation: tick, phase, reason):
        the run ends here, cleanly; everything published so far is complete and goes into the bag."""
        self.failure = f"{kind}: {error}"
        self.stop_reason = self.failure
        self.get_logger().error(self.failure)
        self._finish()

    def fail(self, error: BaseException) -> None:
        """Any other error in a plant callback (a bug, a non-finite result): end the run there too."""
        super().fail(error)
        self.stop_reason = self.stop_reason or self.failure
        self._finish()

    def waiting_tick(self) -> int:
        return int(self.plant.tick)

    def missing_inputs(self) -> list[str]:
        if self.state == WAIT_TORQUES:
            return [name for key, name in (("torques", T.TORQUES.name), ("check", T.COMMAND_CHECK.name))
                    if key not in self._tick_inputs]
        return [T.GAIT_PHASE.name] if self.state == WAIT_PHASE else []
    # --- end faults ---------------------------------------------------------------------------------

    # --- the tick -----------------------------------------------------------------------------
    def _due(self, tick: int) -> float:
        """Wall time (perf_counter) at which `tick` should start in real-time mode."""
        start, first = self._schedule
        return start + (tick - first) * self._period_s

    def _end_reason(self) -> str:
        if self.stop_reason:
            return self.stop_reason
        return self.run_rule.before_tick(self.plant.t, self.plant.tick)[1]

    def _start_tick(self) -> None:
        reason = self._end_reason()
        if reason:
            self.stop_reason = reason
            self._finish()
            return
        tick, t = self.plant.tick, self.plant.t
        self.progress()                # faults: the watchdog counts from the start of the tick
        self._data_pubs[T.CLOCK.name].publish(cdr.clock_cdr(tick, self.tick_clock.period_ns))
        if self._yield_after_clock:
            # real time, composed: let the subscribers /clock just woke (their threads may be queued
            # on this CPU) take it now, before this thread goes on with the other nodes' callbacks
            for _ in range(REAL_TIME_YIELDS):
                os.sched_yield()
        self.published[T.CLOCK.name] += 1
        self.publish_cdr(T.PRE_SWITCH_PHASE.name, self.phase_out.cdr(tick, t, [self.plant.phase]))
        self.publish_cdr(T.PRE_SWITCH_KEY_POINTS.name, self.points_out.cdr(tick, t, self.plant.key_points()))
        self.state = WAIT_PHASE

    def _expect(self, state: str, tick: int, what: str) -> bool:
        if self.state == state and tick == self.plant.tick:
            return True
        self.lockstep_error(LockstepError(
            f"{what} of tick {tick} while at tick {self.plant.tick} in state {self.state}"))
        return False

    def _on_phase(self, msg) -> None:
        tick, _, phase = codec.decode_phase(msg)          # checked: BadMessage is rejected
        if not self._expect(WAIT_PHASE, tick, "phase"):
            return
        try:
            self.plant.set_phase(phase)
        except self.plant_error as error:                  # e.g. IK re-initialisation failed
            self._fail_run(error)
            return
        if not self.phase_runs or phase != self.phase_runs[-1][0]:
            self.phase_runs.append([int(phase), tick])
        if self.run_rule.phase_selected(phase):
            # the run ends here, before tick k is stepped, exactly as the in-process runner ends
            self.stop_reason = self.run_rule.cycles_reason
            if self.phase_runs[-1][1] == tick:
                self.phase_runs.pop()         # tick k is not part of the run
            self._finish()
            return
        t = self.plant.t
        self.publish_cdr(T.JOINT_STATES.name, self.joint_out.cdr(tick, self.plant.q, self.plant.qd))
        point_states = np.stack([self.plant.key_points(), self.plant.key_point_velocities()])
        self.publish_cdr(T.KEY_POINT_STATES.name, self.point_states_out.cdr(tick, t, point_states))
        self.state = WAIT_TORQUES

    def _on_torques(self, msg) -> None:
        # checked (12 finite values of tick k): a rejected message leaves the plant waiting for a valid
        # one of its tick, so the core never integrates a non-finite torque
        tick, t, torques = codec.decode_joint_vector(msg)
        if not self._expect(WAIT_TORQUES, tick, "torques") or not self._first_of_tick("torques", tick):
            return
        self._tick_inputs["torques"] = (t, torques.reshape(-1))
        self._maybe_step(tick)

    def _on_command_check(self, msg) -> None:
        tick, _, u, header = codec.checked(msg, T.COMMAND_CHECK_LAYOUT)
        if not self._expect(WAIT_TORQUES, tick, "command check") or not self._first_of_tick("check", tick):
            return
        self._tick_inputs["check"] = u.reshape(-1) if header[-1] == 1.0 else None
        self._maybe_step(tick)

    def _first_of_tick(self, what: str, tick: int) -> bool:
        if what in self._tick_inputs:
            self.lockstep_error(LockstepError(f"a second {what} message of tick {tick}"))
            return False
        return True

    def _maybe_step(self, tick: int) -> None:
        """Tick k steps once its torques and the command they realise are in (either order)."""
        if len(self._tick_inputs) < 2:
            return
        (t, torques), u = self._tick_inputs["torques"], self._tick_inputs["check"]
        self._tick_inputs = {}
        kin = self.plant.kinematics()                 # the state of tick k, for the contract monitor
        phase = self.plant.phase
        try:
            out = self.plant.step(torques)
        except self.plant_error as error:
            self._fail_run(error)
            return
        self._publish_results(tick, t, torques, out)
        residual, loop = self.contract.measure(kin, u, out.qdd)
        self.publish_cdr(T.PLANT_CONTRACT.name, self.contract_out.cdr(tick, t, [residual, loop]))
        try:
            self.contract.check(tick, phase, residual, loop)
        except ContractViolation as error:
            self._fail_run(error, "contract violation")
            return
        try:
            self.plant.check_contacts(out)            # contact.check: fail, once the tick is published
        except ContactViolation as error:
            self._fail_run(error, "contact violation")
            return
        self.state = IDLE
        if self.plant.tick % self.status_every == 0:
            self._publish_status()
        if not self.real_time or self.stop_reason:
            self._start_tick()
            return
        if self._schedule is None:
            # the first tick pays every stage's one-time set-up (lazy imports, first use of the
            # compiled kernels, message layouts; ~0.2 s): the 100 Hz schedule starts after it, and
            # its duration is reported as first_tick_s rather than as a burst of catch-up misses
            self.first_tick_s = time.perf_counter() - self.wall_start
            self._schedule = (time.perf_counter(), int(self.plant.tick))
            self._start_tick()
            return
        due = self._due(int(self.plant.tick))
        lateness = time.perf_counter() - due
        if lateness > 1e-3:            # the next tick is overdue: a missed deadline, start it now
            self.deadline_misses += 1
        elif lateness < 0.0:           # on time: start it on the beat
            # only once tick k is complete and k + 1 is not due yet: nothing of this node waits
            wait_until(due)
        self.start_lateness.append(time.perf_counter() - due)
        self._start_tick()

    def _publish_results(self, tick: int, t: float, torques, out) -> None:
        self.publish_cdr(T.APPLIED_EFFORT.name, self.effort_out.cdr(tick, effort=torques))
        self.publish_cdr(T.JOINT_ACCEL.name, self.accel_out.cdr(tick, t, out.qdd))
        self.publish_cdr(T.REACTIONS.name, self.reactions_out.cdr(tick, t, out.reactions))
        self.publish_cdr(T.LOOP_ERROR.name, self.loop_error_out.cdr(tick, t, [out.loop_error]))
        cop = self._publish_wrenches(tick, self._ground_topics, out.ground, "cop")
        self.publish_cdr(T.GROUND_COP.name, self.cop_out.cdr(tick, t, cop))
        points = self._publish_wrenches(tick, self._joint_topics, out.joints, "point")
        self.publish_cdr(T.JOINT_POINTS.name, self.joint_points_out.cdr(tick, t, points))
        self.publish_cdr(T.CONTACT.name, self.contact_out.cdr(tick, t, out.contact_rows))

    def _publish_wrenches(self, tick: int, topics, wrenches: dict, where: str) -> np.ndarray:
        """A WrenchStamped for each (name, topic, layout) of `topics` that `wrenches` holds; returns
        their `where` points (CoP or joint point) concatenated, NaN for the ones it does not hold."""
        period_ns = self.tick_clock.period_ns
        points = [_NAN3] * len(topics)
        for i, (name, topic, layout) in enumerate(topics):
            wrench = wrenches.get(name)
            if wrench is None:
                continue
            points[i] = getattr(wrench, where)
            self.publish_signed(topic, layout.encode(tick, period_ns, wrench.force, wrench.moment))
        return np.concatenate(points)

    def _status(self) -> dict:
        return {"tick": int(self.plant.tick), "t": float(self.plant.t), "phase": int(self.plant.phase),
                "cycles": self.run_rule.completed, "wall_s": time.perf_counter() - self.wall_start}

    def _publish_status(self) -> None:
        self.publish_control(self.status_pub, c.STATUS, self._status())

    # --- the end ------------------------------------------------------------------------------
    def _finish(self) -> None:
        if self.state == DONE:
            return
        self.state = DONE
        self.stop_watchdog()
        self.wall_end = time.perf_counter()
        wall = self.wall_end - self.wall_start if self.started else 0.0
        ticks = int(self.plant.tick)
        self._publish_status()
        self.report(ticks=ticks, t_end=float(self.plant.t), cycles=self.run_rule.completed,
                    phase_runs=self.phase_runs, stop_reason=self.stop_reason,
                    wall_s=wall, ticks_per_s=ticks / wall if wall > 0 else 0.0,
                    real_time=self.real_time, deadline_misses=self.deadline_misses,
                    start_lateness_s=_quantiles(self.start_lateness), first_tick_s=self.first_tick_s)

        self.get_logger().info(f"run ended after {ticks} ticks ({self.stop_reason})")


def _quantiles(values) -> dict | None:
    """p50 / p99 / max of the real-time start lateness (None outside real time)."""
    if not len(values):
        return None
    a = np.asarray(values)
    return {"n": int(a.size), "median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def main(argv=None) -> int:
    return run_node(PlantNode, sys.argv if argv is None else argv)


if __name__ == "__main__":
    sys.exit(main())
