"""Start the humanoid_gait graph, run it for N gait cycles (or seconds), record a bag, print a summary.

    humanoid-gait bringup [options] [key:=value ...] [--ros-args -p key:=value ...]
    python -m humanoid_gait.bringup ...        ros2 run humanoid_gait bringup ...

By default every node is its own OS process (one process group, ended by PID at the end);
`--composed` runs them all in this process on one executor. Start-up is deterministic: every node
announces on the latched /humanoid_gait/ready topic once all its links are matched, and the plant
starts tick 0 only when it has heard from all. The end is deterministic too: the plant reports,
then every node reports what it published, the recorder drains to those counts, finalises the bag
and reports what it recorded. SIGINT/SIGTERM asks the plant to stop at the next tick boundary and
goes through the same end; a second signal, or a deadline, ends the children by PID.

The visualizer (/viz/walker, /viz/tracking) runs by default and is recorded (`--no-viz` leaves it
out); `controller:=<spec>` picks the control law (opc, resolved_acceleration, package.module:Class or
an entry point of humanoid_gait.controllers); `--live` serves the run to Foxglove over WebSocket.

The run's ROS domain is $ROS_DOMAIN_ID, else 0, as for replay and every ROS 2 tool (`--domain-id auto`:
a free one). The options and the run plan are in humanoid_gait.run_plan, the fault handling in
humanoid_gait.supervision, the summary in humanoid_gait.run_summary. Exit codes: 0 the run ended
cleanly, 1 it failed (a fault, a stop before the end), 2 a configuration mistake (nothing started).
"""
from __future__ import annotations

import argparse
import ctypes
import json
import os
import shutil
import signal
import subprocess
import sys
import time
import traceback
from typing import Any

import rclpy
from rclpy.parameter import Parameter
from rclpy.signals import SignalHandlerOptions
from rclpy.task import Future

from humanoid_gait import compiled, realtime
from humanoid_gait import supervision as sv
from humanoid_gait.config import ConfigError
from humanoid_gait.errors import GaitError
from humanoid_gait.live.foxglove_server import FoxgloveLive
from humanoid_gait.live.live_node import LiveNode, default_topics
from humanoid_gait.model.phases import PHASES
from humanoid_gait.nodes import auth
from humanoid_gait.nodes import contract as c
from humanoid_gait.nodes.base import GraphNode, control_callback
from humanoid_gait.nodes.computed_torque import ComputedTorqueNode
from humanoid_gait.nodes.controller import ControllerNode
from humanoid_gait.nodes.faults import FAULT
from humanoid_gait.nodes.parameters import core_config_of
from humanoid_gait.nodes.phase_selector import PhaseSelectorNode
from humanoid_gait.nodes.plant import PlantNode
from humanoid_gait.nodes.process import freeze_heap, make_executor, spin_until, wall_clock
from humanoid_gait.nodes.recorder import RecorderNode
from humanoid_gait.nodes.reference_generator import ReferenceGeneratorNode
from humanoid_gait.nodes.visualizer import VisualizerNode
from humanoid_gait.run_plan import (NODE_PARAMETER_FILE, RunPlan, config_dir, parse_args,
                                    ros_parameter_values)
from humanoid_gait.run_summary import print_summary, summarise

STOP_DEADLINE = 20.0       # s of wall time for the plant's end report after a stop request
EXIT_DEADLINE = 5.0        # s for a child to exit after SIGINT before it is killed
REPORT_GRACE = 10.0        # s to wait for the other nodes' reports after the plant's (no recorder)
GRAPH_CHECK_PERIOD = 0.5   # wall s between two looks at the ROS graph for foreign nodes
NODE_CLASSES = {c.PLANT: PlantNode, c.SELECTOR: PhaseSelectorNode, c.REFERENCE: ReferenceGeneratorNode,
                c.CONTROLLER: ControllerNode, c.TORQUE: ComputedTorqueNode, c.RECORDER: RecorderNode,
                c.VISUALIZER: VisualizerNode}
EXIT_OK, EXIT_FAILED, EXIT_CONFIG = 0, 1, 2


# --- the supervisor -------------------------------------------------------------------------------
class Supervisor:
    """Starts the graph, follows the handshake topics, ends the graph, and summarises the run."""

    def __init__(self, plan: RunPlan):
        self.plan = plan
        self.children: dict[str, subprocess.Popen] = {}
        self.nodes: list = []
        self.reports: dict[str, dict] = {}
        self.ready: set[str] = set()
        self.ready_s: dict[str, float] = {}        # wall s from start to each node's ready
        self.stop_requested = ""
        self.stop_deadline = None
        self.signals = 0
        self.last_progress = 0.0
        self.failure = ""
        self.wall_start = time.perf_counter()
        self.faults = sv.FaultMonitor(self)        # node death, hangs, failures
        self.rt_tuning: dict[str, Any] = {}      # real time: what humanoid_gait.realtime could apply
        self._latency_fd = None
        self.live = None               # FoxgloveLive server and its LiveNode (--live)
        self.live_node = None
        self.plant_report_at = None    # wall time of the plant's report (grace for the others' reports)
        # the run key (docs/security.md): drawn here, in a 0600 file for the node processes
        self.run_key = auth.new_key()
        self.key_file = None
        self.signer = auth.ControlSigner(self.run_key, "bringup")
        self.ignored = auth.Ignored(self.say)           # control messages not of the run
        self.intrusions = None                          # IntrusionWatch, once rclpy runs
        self._next_graph_check = 0.0

    # signals: the handler only records; the heartbeat timer acts on it from the executor
    def on_signal(self, signum, _frame) -> None:
        self.signals += 1
        if not self.stop_requested:
            self.stop_requested = signal.Signals(signum).name

    # what the fault monitor uses (supervision.SupervisorView)
    def say(self, text: str) -> None:
        if not self.plan.args.quiet:
            print(f"[bringup] {text}", flush=True)

    def record_failure(self, text: str) -> None:
        self.failure = self.failure or text

    def publish_stop(self, body: dict) -> None:
        self.stop_pub.publish(c.CONTROL_TYPE(data=self.signer.sign(c.STOP, body)))

    def request_stop(self, reason: str) -> None:
        """Stop the plant at the next tick boundary (as SIGINT does), e.g. when the disk is full."""
        self.stop_requested = self.stop_requested or reason

    def finish(self) -> None:
        if not self.done.done():
            self.done.set_result(True)

    def start(self) -> None:
        os.environ.update({k: v for k, v in self.plan.environment().items()
                           if k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")})
        signal.signal(signal.SIGINT, self.on_signal)
        signal.signal(signal.SIGTERM, self.on_signal)
        self._tune_real_time()
        auth.set_run_key(self.run_key)                  # composed nodes take it from this process
        self.key_file = auth.write_key_file(self.run_key)
        self.say(f"run key for nodes joining from outside: {auth.ENV_KEY_FILE}={self.key_file}")
        if not self.plan.composed:
            self._spawn()          # before rclpy starts any thread: fork + preexec_fn stay safe
        # never sys.argv: rcl would read our key:=value options (controller:=opc) as deprecated remaps
        rclpy.init(args=["bringup", "--ros-args", *enclave_args("bringup")] if enclave_args("bringup") else ["bringup"],
                   domain_id=self.plan.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.node = rclpy.create_node("bringup", start_parameter_services=False, enable_rosout=False,
                                      parameter_overrides=[Parameter("start_type_description_service", value=False)],
                                      cli_args=["--ros-args", *self.plan.ros_arguments()], use_global_arguments=False)
        self.stop_pub = self.node.create_publisher(c.CONTROL_TYPE, c.STOP, c.LATCHED_QOS)
        # the switch schedule (--switch): requests on the control plane, latched, before tick 0; the
        # controller is ready only once it holds all of them (switch_requests)
        self.switch_pub = self.node.create_publisher(c.CONTROL_TYPE, c.SWITCH, c.REQUEST_QOS)
        for request in self.plan.switches:
            self.switch_pub.publish(c.CONTROL_TYPE(data=self.signer.sign(
                c.SWITCH, {"tick": request.tick, "controller": request.law})))
        if self.plan.external_controller:
            params = self.plan.write_parameter_file(c.CONTROLLER)
            self.say(f"controller:=external: waiting up to {self.plan.args.startup_timeout:g} s for a node named "
                     f"{c.CONTROLLER} in namespace {self.plan.namespace} of domain {self.plan.domain_id} "
                     f"(docs/external_node.md); its run key: {auth.ENV_KEY_FILE}={self.key_file}; its parameters: {params}"
                     + (f"; its ROS arguments: {' '.join(self.plan.ros_arguments())}" if self.plan.ros_arguments() else ""))
        for topic, callback in self.control_callbacks():
            self.node.create_subscription(c.CONTROL_TYPE, topic, callback, c.LATCHED_QOS)
        self.intrusions = sv.IntrusionWatch(self, self.node, self.plan.node_names, self.plan.args.on_intrusion)
        self.node.create_timer(0.05, self._heartbeat, clock=wall_clock())
        self.executor = make_executor()
        self.executor.add_node(self.node)
        self.done = Future()
        if self.plan.live:
            self._start_live()
        if self.plan.composed:
            self._compose()
        freeze_heap()
        if self.plan.composed and self.rt_tuning.get("fifo_priority"):
            # composed, every node runs in this process: it takes the loop's priority once set up
            realtime.set_process_fifo(self.rt_tuning["fifo_priority"])

    def _start_live(self) -> None:
        """The Foxglove WebSocket server and the node forwarding every data topic to it, in this
        process, on the supervisor's executor (it only subscribes: the loop never waits for it)."""
        args = self.plan.args
        try:
            self.live = FoxgloveLive(port=args.live_port, host=args.live_host)
        except Exception as error:            # e.g. the port is taken: say so, end the run cleanly
            self.failure = f"live server on {args.live_host}:{args.live_port}: {error}"
            self.finish()
            return
        self.live_url = self.live.url          # the server's port reads 0 once it has stopped
        dt = core_config_of(self.plan.parameters[c.PLANT])["simulation"]["dt"]
        # the run's topics under their resolved names (namespace, remaps)
        topics = [(self.node.resolve_topic_name(c.ros_name(name)), msg_type) for name, msg_type in default_topics()]
        self.live_node = LiveNode(self.live, topics, tick_period=dt)
        self.executor.add_node(self.live_node)
        print(f"[bringup] live: Foxglove WebSocket server on {self.live_url} "
              f"(Foxglove: Open connection > Foxglove WebSocket > {self.live_url}; "
              f"layout config/foxglove_layout.json)", flush=True)

    def _stop_live(self) -> None:
        if self.live_node is not None:
            self.executor.remove_node(self.live_node)
            self.live_node.destroy_node()
            self.live_node = None
        if self.live is not None:
            self.live.close()

    def _compose(self) -> None:
        GraphNode.composed_ros_arguments = self.plan.ros_arguments()      # namespace and remaps
        for name in reversed(self.plan.started_nodes):     # recorder first, plant last
            node = NODE_CLASSES[name](parameters=ros_parameter_values(self.plan.parameters[name]))
            self.nodes.append(node)
            self.executor.add_node(node)

    def _tune_real_time(self) -> None:
        """Real time: hold the CPUs' wake-up latency at 0 µs and run the loop's processes at
        SCHED_FIFO, each where permitted (humanoid_gait.realtime); say what was applied."""
        if not self.plan.tuned:
            return
        self._latency_fd, self.rt_tuning = realtime.tune(self.plan.rt_priority, self.plan.low_latency)
        self.say(f"real-time tuning: {realtime.describe(self.rt_tuning)}"
                  + (" for the plant and the stages" if self.rt_tuning["fifo_priority"] else ""))

    def _spawn(self) -> None:
        env = self.plan.environment()
        env.pop(auth.ENV_KEY, None)                     # the key itself never goes into an environment
        env[auth.ENV_KEY_FILE] = str(self.key_file)
        # with JIT kernels (no AOT build), compile (first run on a machine) or load them once here,
        # so the node processes load them from numba's cache instead of each compiling them at once
        t0 = time.perf_counter()
        backend = compiled.warm()
        self.say(f"core kernels: {backend}, ready in {time.perf_counter() - t0:.1f} s")
        group = None
        fifo = self.rt_tuning.get("fifo_priority", 0)
        for name in reversed(self.plan.started_nodes):
            params = self.plan.write_parameter_file(name)
            log = open(self.plan.log_dir / f"{name}.log", "wb")
            cmd = [sys.executable, "-m", f"humanoid_gait.nodes.{name}", "--ros-args", "--params-file", str(params),
                   *self.plan.ros_arguments(), *enclave_args(name)]
            # the loop's processes take SCHED_FIFO themselves, once set up (nodes.base.run_node)
            child_env = dict(env, **{realtime.ENV_PRIORITY: str(fifo)}) if fifo and name in c.STAGE_NODES else env
            proc = subprocess.Popen(cmd, env=child_env, stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT, process_group=0 if group is None else group,
                                    preexec_fn=_die_with_parent)
            log.close()
            group = proc.pid if group is None else group
            self.children[name] = proc
            self.say(f"started {name} (pid {proc.pid})")

    # handshake callbacks
    def control_callbacks(self) -> list:
        """(topic, std_msgs/String callback) of each handshake topic bringup follows: only verified
        messages of the run reach the handlers, anything else is counted in self.ignored."""
        return [(topic, control_callback(self.run_key, topic, handler, self.ignored))
                for topic, handler in ((c.READY, self._on_ready), (c.REPORT, self._on_report),
                                       (c.STATUS, self._on_status), (FAULT, self.faults.on_fault))]

    def _on_ready(self, body: dict) -> None:
        name = body.get("node")
        if isinstance(name, str) and name not in self.ready:
            self.ready.add(name)
            self.ready_s[name] = time.perf_counter() - self.wall_start
            if set(self.plan.node_names) <= self.ready:
                self.say(f"all {len(self.ready)} nodes ready after {time.perf_counter() - self.wall_start:.2f} s "
                          f"(domain {self.plan.domain_id}, {'composed' if self.plan.composed else 'processes'})")

    def _on_status(self, status: dict) -> None:
        now = time.perf_counter()
        if now - self.last_progress >= 1.0:
            self.last_progress = now
            rate = status["tick"] / status["wall_s"] if status["wall_s"] > 0 else 0.0
            self.say(f"tick {status['tick']:6d}  t = {status['t']:7.2f} s  phase {PHASES[status['phase']]}  "
                      f"cycles {status['cycles']}  {rate:6.0f} ticks/s")

    def _on_report(self, body: dict) -> None:
        if "node" not in body:
            raise ValueError("a report without a node name")
        self.reports[body["node"]] = body
        self.faults.on_report(body)                 # a node's failure (the plant's numerical one)
        final = c.RECORDER if self.plan.record else c.PLANT
        if body["node"] == c.PLANT and self.plant_report_at is None:
            self.plant_report_at = time.perf_counter()
        # without a recorder: wait (REPORT_GRACE at most, see _heartbeat) for every node's counts;
        # a dead or hung ("lost") node will not report
        if (final in self.reports or final in self.faults.lost) and self.faults.finished():
            self.finish()

    def _heartbeat(self) -> None:
        now = time.perf_counter()
        if self.stop_requested and self.stop_deadline is None:
            self.stop_deadline = now + STOP_DEADLINE
            self.say(f"{self.stop_requested}: stopping the plant at the next tick boundary")
            self.publish_stop({"reason": self.stop_requested})
        # the deadline is for the plant's end; after its report the end deadlines of the fault monitor
        # hold (the recorder's drain, an observer's report)
        overdue = self.stop_deadline is not None and now > self.stop_deadline and self.plant_report_at is None
        if self.signals >= 2 or overdue:
            self.failure = self.failure or "stopped before the graph ended cleanly"
            self.finish()
        self.faults.check(now)      # a child died, a node hangs, abort and end deadlines
        if self.intrusions is not None and now >= self._next_graph_check:
            self._next_graph_check = now + GRAPH_CHECK_PERIOD
            self.intrusions.check()
        if (not self.plan.record and self.plant_report_at is not None
                and now - self.plant_report_at > REPORT_GRACE):
            self.finish()           # no recorder: the plant's report ends the run; the rest had their grace
        missing = set(self.plan.node_names) - self.ready
        if missing and now - self.wall_start > self.plan.args.startup_timeout:
            self.failure = f"nodes not ready after {self.plan.args.startup_timeout} s: {sorted(missing)}"
            if self.plan.external_controller and c.CONTROLLER in missing:
                self.failure += (f" (controller:=external: no node named {c.CONTROLLER} joined in namespace "
                                 f"{self.plan.namespace} of domain {self.plan.domain_id}; see docs/external_node.md)")
            self.finish()

    def run(self) -> None:
        spin_until(self.executor, self.done)

    def stop(self) -> None:
        """End every child (SIGINT, deadline, SIGKILL, all by PID) and the in-process nodes."""
        for proc in self.children.values():
            if proc.poll() is None:
                proc.send_signal(signal.SIGINT)
        deadline = time.monotonic() + EXIT_DEADLINE
        for name, proc in self.children.items():
            try:
                proc.wait(timeout=max(deadline - time.monotonic(), 0.01))
            except subprocess.TimeoutExpired:
                self.say(f"{name} (pid {proc.pid}) did not exit in {EXIT_DEADLINE} s: killing it")
                proc.kill()
                proc.wait()
        executor = getattr(self, "executor", None)      # none when the start failed early
        for node in self.nodes:
            node.close()
            if executor is not None:
                executor.remove_node(node)
            node.destroy_node()
        if executor is not None:
            self._stop_live()
        if self._latency_fd is not None:
            os.close(self._latency_fd)          # releases the wake-up latency request
            self._latency_fd = None
        if getattr(self, "intrusions", None) is not None:
            self.intrusions.check()             # the last look, before the run's own nodes are gone
        if executor is not None:
            executor.shutdown()
        if getattr(self, "node", None) is not None:
            self.node.destroy_node()
        rclpy.try_shutdown()
        auth.remove_key_file(self.key_file)


ENCLAVE_ROOT = "/humanoid_gait"      # SROS2: the enclave of each process is ENCLAVE_ROOT/<node name>


def enclave_args(process: str) -> list[str]:
    """`--enclave /humanoid_gait/<process>` when ROS_SECURITY_ENABLE=true (SROS2, docs/security.md);
    composed, every node lives in bringup's process and enclave."""
    if os.environ.get("ROS_SECURITY_ENABLE", "").lower() != "true":
        return []
    return ["--enclave", f"{ENCLAVE_ROOT}/{process}"]


try:
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)     # loaded before any fork
except OSError:
    _LIBC = None
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Child set-up (between fork and exec): receive SIGTERM if bringup dies, so no node outlives it."""
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))


def _save_traceback(plan: RunPlan) -> str:
    """The current exception's traceback into the run's log directory (not onto the user's terminal):
    ' (traceback: <file>)', or '' when it cannot be written."""
    try:
        path = plan.log_dir / "bringup.traceback.txt"
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(traceback.format_exc())
    except OSError:
        return ""
    return f" (traceback: {path})"


def prepare_run(args: argparse.Namespace, overrides: dict[str, Any], files: list[str]) -> RunPlan:
    """The run plan, checked completely before any process starts (humanoid_gait.supervision): parameter
    files, node parameters and core keys with their overrides, the starting posture, the controller;
    then the run's ROS domain and bag are locked against parallel runs. Raises ConfigError/GaitError."""
    sv.check_walker_config(args.walker_config)
    defaults = [config_dir() / NODE_PARAMETER_FILE]
    sv.check_parameter_files([f for f in defaults if f.is_file()] + list(files),
                             [*c.STAGE_NODES, c.RECORDER, c.VISUALIZER])
    plan = RunPlan(args, overrides, files)
    sv.validate_plan(plan)
    sv.check_destinations(plan)
    note = sv.run_note(plan.run_name)
    sv.claim_domain(plan.domain_id, note, plan.namespace)
    if plan.record:
        sv.claim_bag(plan.bag_path, note)
        sv.check_existing_bag(plan)
    return plan


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    try:                                  # a mistake stops the run here: exit 2, no child, no bag
        args, overrides, files = parse_args(argv)
        plan = prepare_run(args, overrides, files)
    except (ConfigError, GaitError, ValueError) as error:
        kind = "configuration error: " if isinstance(error, ConfigError) else ""
        print(f"bringup: {kind}{error}", file=sys.stderr, flush=True)
        return EXIT_CONFIG
    except OSError as error:              # e.g. a lock or the bag directory cannot be touched
        print(f"bringup: {error.strerror or error}" + (f": {error.filename}" if error.filename else ""),
              file=sys.stderr, flush=True)
        return EXIT_CONFIG
    except KeyboardInterrupt:             # Ctrl-C before anything started: nothing to end
        print("bringup: interrupted before the run started", file=sys.stderr, flush=True)
        return 130
    wall = time.perf_counter()
    sup = Supervisor(plan)
    try:
        sup.start()
        sup.run()
    except (ConfigError, GaitError, ValueError) as error:   # composed mode: a node's constructor
        sup.failure = f"configuration: {error}"
    except OSError as error:              # e.g. the disk filled up while the run was being set up
        sup.failure = f"bringup: {error.strerror or error}" + (f": {error.filename}" if error.filename else "")
    except Exception as error:            # never leave without ending the children and the bag
        sup.failure = f"internal error in bringup: {error!r}{_save_traceback(plan)}"
    finally:
        sup.faults.note_unreported_observers()
        sup.stop()
    summary = summarise(plan, sup, time.perf_counter() - wall)
    summary_error = ""
    if plan.summary_path is not None:
        try:
            plan.summary_path.parent.mkdir(parents=True, exist_ok=True)
            plan.summary_path.write_text(json.dumps(summary, indent=2))
        except OSError as error:          # e.g. the disk is full: one line, the printed summary stays
            summary_error = f"bringup: cannot write the summary {plan.summary_path}: {error.strerror or error}"
    if not plan.record and plan.log_dir.is_dir():
        if summary["ok"]:
            shutil.rmtree(plan.log_dir, ignore_errors=True)     # the temporary logs of a run without a bag
        else:
            print(f"[bringup] logs: {plan.log_dir}", flush=True)
    if not args.quiet:
        print_summary(summary)
        if plan.summary_path is not None and not summary_error:
            print(f"[bringup] summary: {plan.summary_path}")
    if summary_error:
        print(summary_error, file=sys.stderr, flush=True)
        return EXIT_FAILED
    return EXIT_OK if summary["ok"] else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
