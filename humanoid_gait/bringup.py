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
"""
from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import yaml

from humanoid_gait.config import flatten

NODE_MODULES = ("plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque")
STOP_DEADLINE = 20.0       # s of wall time for the graceful end after a stop request
EXIT_DEADLINE = 5.0        # s for a child to exit after SIGINT before it is killed
PACKAGE_DIR = Path(__file__).resolve().parent
NODE_PARAMETER_FILE = "nodes.yaml"
# --- issue 4/7: visualizer, controller selection, live view -------------------------------------
VISUALIZER_NODE = "visualizer"
LIVE_DEFAULT_PORT = 8765
LIVE_DEFAULT_HOST = "127.0.0.1"
REPORT_GRACE = 10.0        # s to wait for the other nodes' reports after the plant's (no recorder)
DEFAULT_RT_PRIORITY = 10   # real time: SCHED_FIFO priority of the loop's processes (humanoid_gait.realtime)
# --- end issue 4/7 -------------------------------------------------------------------------------


# --- configuration ------------------------------------------------------------------------------
def config_dir() -> Path:
    """config/ of a source checkout, else share/humanoid_gait/config of the install."""
    source = PACKAGE_DIR.parent / "config"
    if source.is_dir():
        return source
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory("humanoid_gait")) / "config"
    except Exception:
        return Path(sys.prefix) / "share" / "humanoid_gait" / "config"


def parse_value(text: str) -> Any:
    """A command-line parameter value, typed as ROS 2 types it (YAML)."""
    return yaml.safe_load(text) if text != "" else ""


def read_parameter_file(path: Path, node: str | None = None) -> dict[str, Any]:
    """Parameters of a ROS 2 parameter file that apply to `node` ('/**' then the node's own section)."""
    doc = yaml.safe_load(Path(path).read_text()) or {}
    params: dict[str, Any] = {}
    for scope in ("/**", "**", node, f"/{node}" if node else None):
        if scope and isinstance(doc.get(scope), dict):
            params.update(flatten(doc[scope].get("ros__parameters", {}) or {}))
    return params


def split_cli_overrides(items: list[str]) -> tuple[dict[str, Any], list[str]]:
    """`key:=value` items and `--ros-args -p key:=value --params-file f` into (overrides, files)."""
    overrides, files, i = {}, [], 0
    while i < len(items):
        item = items[i]
        if item in ("--ros-args", "--"):
            i += 1
            continue
        if item in ("-p", "--param") and i + 1 < len(items):
            item = items[i + 1]
            i += 1
        elif item == "--params-file" and i + 1 < len(items):
            files.append(items[i + 1])
            i += 2
            continue
        if ":=" not in item:
            from humanoid_gait.config import ConfigError        # faults: exit 2, one message
            raise ConfigError(f"command-line parameter {item!r}: expected key:=value")
        key, value = item.split(":=", 1)
        overrides[key] = parse_value(value)
        i += 1
    return overrides, files


def domain_in_use(domain_id: int) -> bool:
    """Whether some DDS participant already holds the first unicast discovery port of the domain
    (RTPS port mapping: 7400 + 250 d + 10 for participant 0)."""
    import socket
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        try:
            probe.bind(("0.0.0.0", 7400 + 250 * domain_id + 10))
        except OSError:
            return True
    return False


def free_domain_id() -> int:
    """A domain id for this run: ROS_DOMAIN_ID if set, else a random one in 1..101 (valid with the
    default port mapping; 0, the common default, avoided) that no participant on this host uses."""
    env = os.environ.get("ROS_DOMAIN_ID")
    if env:
        return int(env)
    # faults: and that no other bringup on this host holds (a lock kept for the life of this process)
    from humanoid_gait.supervision import claim_free_domain
    return claim_free_domain(domain_in_use)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="humanoid-gait bringup", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--composed", action="store_true", help="run all nodes in this process (one executor)")
    p.add_argument("--cycles", type=int, default=None, help="gait cycles to run (default 2)")
    p.add_argument("--seconds", type=float, default=None, help="sim seconds to run instead of cycles")
    p.add_argument("--max-ticks", type=int, default=None, help="stop after this many ticks")
    p.add_argument("--real-time", action="store_true", help="pace the plant to the wall clock (100 Hz)")
    p.add_argument("--bag-dir", default="bags", help="directory of the recorded bag (default bags/)")
    p.add_argument("--run-name", default=None, help="bag name without .mcap (default run-<time>)")
    p.add_argument("--no-bag", action="store_true", help="run without the recorder")
    p.add_argument("--walker-config", default=None, help="core config file (default config/walker.yaml)")
    p.add_argument("--params-file", action="append", default=[], help="extra ROS 2 parameter file")
    p.add_argument("--domain-id", type=int, default=None, help="ROS_DOMAIN_ID (default: env or random)")
    p.add_argument("--startup-timeout", type=float, default=120.0, help="wall s to wait for all nodes")
    p.add_argument("--summary-json", default=None, help="where to write the summary (default next to the bag)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    # --- issue 4/7 ---
    p.add_argument("--no-viz", action="store_true", help="run without the visualizer node (/viz/*)")
    p.add_argument("--controller", default=None,
                   help="control law: opc (default), resolved_acceleration, package.module:Class, or an "
                        "entry-point name of group humanoid_gait.controllers (same as controller:=SPEC)")
    p.add_argument("--live", action="store_true",
                   help="serve the run over the Foxglove WebSocket protocol (implies --real-time)")
    p.add_argument("--live-port", type=int, default=LIVE_DEFAULT_PORT,
                   help=f"port of the live server (default {LIVE_DEFAULT_PORT}; 0 = any free port)")
    p.add_argument("--live-host", default=LIVE_DEFAULT_HOST,
                   help=f"interface of the live server (default {LIVE_DEFAULT_HOST}, loopback only)")
    p.add_argument("--no-real-time", action="store_true", help="with --live: run flat out, not at 100 Hz")
    p.add_argument("--rt-tuning", action=argparse.BooleanOptionalAction, default=None,
                   help="hold the CPUs' wake-up latency at 0 µs and run the plant and the stages at SCHED_FIFO, "
                        "where permitted (default: on with --real-time, off otherwise; also speeds up a "
                        "lockstep run); see humanoid_gait.realtime")
    p.add_argument("--rt-priority", type=int, default=None, metavar="P",
                   help="with the tuning: SCHED_FIFO priority of the loop's processes (default 10; 0 = normal "
                        "scheduling)")
    p.add_argument("--no-low-latency", action="store_true",
                   help="with the tuning: do not hold the CPUs' wake-up latency at 0 µs (/dev/cpu_dma_latency)")
    # --- end issue 4/7 ---
    p.add_argument("overrides", nargs="*", help="key:=value parameters (node or core config keys)")
    return p


def parse_args(argv: list[str]) -> tuple[argparse.Namespace, dict[str, Any], list[str]]:
    ros_args: list[str] = []
    if "--ros-args" in argv:
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    args = build_parser().parse_args(argv)
    overrides, files = split_cli_overrides(list(args.overrides) + ros_args)
    return args, overrides, list(args.params_file) + files


class RunPlan:
    """Everything a run needs to know, resolved once: parameters per node, paths, environment."""

    def __init__(self, args: argparse.Namespace, overrides: dict[str, Any], param_files: list[str]):
        self.args = args
        self.composed = args.composed
        self.record = not args.no_bag
        self.domain_id = args.domain_id if args.domain_id is not None else free_domain_id()
        self.run_name = args.run_name or time.strftime("run-%Y%m%d-%H%M%S") + f"-{os.getpid()}"
        self.bag_dir = Path(args.bag_dir).resolve()
        self.bag_path = self.bag_dir / f"{self.run_name}.mcap"
        self.summary_path = Path(args.summary_json) if args.summary_json else self.bag_dir / f"{self.run_name}.summary.json"
        self.log_dir = self.bag_dir / f"{self.run_name}.logs"
        cfg_dir = config_dir()
        walker = args.walker_config or (cfg_dir / "walker.yaml")
        # node parameters: config/nodes.yaml, then the given files; the core's own files
        # (walker.yaml and any others) are read by the core's load_config
        self.files = [f for f in [cfg_dir / NODE_PARAMETER_FILE] if f.is_file()] + [Path(f) for f in param_files]
        common: dict[str, Any] = {}
        if Path(walker).is_file():
            common["walker_config"] = str(Path(walker).resolve())
        run_limits = {"cycles": args.cycles, "seconds": args.seconds, "max_ticks": args.max_ticks}
        if args.seconds is not None and args.cycles is None:
            run_limits["cycles"] = 0
        common.update({k: v for k, v in run_limits.items() if v is not None})
        # --- issue 4/7: visualizer, controller, live ---
        self.visualize = not getattr(args, "no_viz", False)
        self.live = bool(getattr(args, "live", False))
        self.real_time = bool(args.real_time or (self.live and not getattr(args, "no_real_time", False)))
        if self.real_time:
            common["real_time"] = True
        common["expect_visualizer"] = self.visualize
        common["record_viz"] = self.visualize and self.record
        if getattr(args, "controller", None):
            common["controller"] = args.controller
        # --- end issue 4/7 ---
        # real-time tuning (humanoid_gait.realtime): what is asked for; Supervisor.start decides
        tuning = getattr(args, "rt_tuning", None)
        self.tuned = self.real_time if tuning is None else bool(tuning)
        self.rt_priority = 0 if not self.tuned else (
            DEFAULT_RT_PRIORITY if args.rt_priority is None else int(args.rt_priority))
        self.low_latency = self.tuned and not getattr(args, "no_low_latency", False)
        common["expect_recorder"] = self.record
        common["bag_path"] = str(self.bag_path)
        self.node_names = list(NODE_MODULES) + ([VISUALIZER_NODE] if self.visualize else []) \
            + (["recorder"] if self.record else [])
        self.parameters: dict[str, dict[str, Any]] = {}
        for node in self.node_names:
            params: dict[str, Any] = {}
            for f in self.files:
                params.update(read_parameter_file(f, node))
            params.update(common)
            params.update(overrides)
            self.parameters[node] = params

    def environment(self) -> dict[str, str]:
        env = dict(os.environ)
        env["ROS_DOMAIN_ID"] = str(self.domain_id)
        env.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(PACKAGE_DIR / "nodes" / "fastdds_fast_discovery.xml"))
        env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
        env["PYTHONUNBUFFERED"] = "1"
        # one BLAS thread per node process: six processes share two cores, and idle BLAS
        # worker threads spinning on them would starve the loop
        for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
            env.setdefault(var, "1")
        return env

    def write_parameter_file(self, node: str) -> Path:
        """The node's resolved parameters as a ROS 2 parameter file for its process."""
        self.log_dir.mkdir(parents=True, exist_ok=True)
        path = self.log_dir / f"{node}.params.yaml"
        path.write_text(yaml.safe_dump({node: {"ros__parameters": ros_parameter_values(self.parameters[node])}},
                                       sort_keys=True))
        return path


def ros_parameter_values(params: dict[str, Any]) -> dict[str, Any]:
    """Values as ROS 2 parameters accept them: homogeneous lists (ints promoted to floats)."""
    out = {}
    for key, value in params.items():
        if isinstance(value, (list, tuple)) and any(isinstance(v, float) for v in value):
            value = [float(v) for v in value]
        out[key] = value
    return out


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
        # --- faults: node death, hangs, failures (humanoid_gait.supervision) ---
        from humanoid_gait.supervision import FaultMonitor
        self.faults = FaultMonitor(self)
        self.rt_tuning: dict[str, Any] = {}      # real time: what humanoid_gait.realtime could apply
        self._latency_fd = None
        self.live = None               # issue 7: FoxgloveLive server and its LiveNode (--live)
        self.live_node = None
        self.plant_report_at = None    # wall time of the plant's report (grace for the others' reports)

    # signals: the handler only records; the heartbeat timer acts on it from the executor
    def on_signal(self, signum, _frame) -> None:
        self.signals += 1
        if not self.stop_requested:
            self.stop_requested = signal.Signals(signum).name

    def start(self) -> None:
        import rclpy
        from rclpy.signals import SignalHandlerOptions
        from humanoid_gait.nodes import contract as c
        from humanoid_gait.nodes.base import make_executor, wall_clock

        os.environ.update({k: v for k, v in self.plan.environment().items()
                           if k in ("ROS_DOMAIN_ID", "ROS_AUTOMATIC_DISCOVERY_RANGE", "FASTRTPS_DEFAULT_PROFILES_FILE")})
        signal.signal(signal.SIGINT, self.on_signal)
        signal.signal(signal.SIGTERM, self.on_signal)
        self._tune_real_time()
        if not self.plan.composed:
            self._spawn()          # before rclpy starts any thread: fork + preexec_fn stay safe
        rclpy.init(domain_id=self.plan.domain_id, signal_handler_options=SignalHandlerOptions.NO)
        self.c = c
        from rclpy.parameter import Parameter
        self.node = rclpy.create_node("bringup", start_parameter_services=False, enable_rosout=False,
                                      parameter_overrides=[Parameter("start_type_description_service", value=False)])
        self.stop_pub = self.node.create_publisher(c.CONTROL_TYPE, c.STOP, c.LATCHED_QOS)
        self.node.create_subscription(c.CONTROL_TYPE, c.READY, self._on_ready, c.LATCHED_QOS)
        self.node.create_subscription(c.CONTROL_TYPE, c.REPORT, self._on_report, c.LATCHED_QOS)
        self.node.create_subscription(c.CONTROL_TYPE, c.STATUS, self._on_status, c.LATCHED_QOS)
        from humanoid_gait.nodes.faults import FAULT
        self.node.create_subscription(c.CONTROL_TYPE, FAULT, self.faults.on_fault, c.LATCHED_QOS)
        self.node.create_timer(0.05, self._heartbeat, clock=wall_clock())
        self.executor = make_executor()
        self.executor.add_node(self.node)
        self.done = rclpy.task.Future()
        if self.plan.live:
            self._start_live()
        if self.plan.composed:
            self._compose()
        from humanoid_gait.nodes.base import freeze_heap
        freeze_heap()
        if self.plan.composed and self.rt_tuning.get("fifo_priority"):
            # composed, every node runs in this process: it takes the loop's priority once set up
            from humanoid_gait.realtime import set_process_fifo
            set_process_fifo(self.rt_tuning["fifo_priority"])

    # --- issue 7: live view -------------------------------------------------------------------------
    def _start_live(self) -> None:
        """The Foxglove WebSocket server and the node forwarding every data topic to it, in this
        process on the supervisor's executor (it only subscribes: the loop never waits for it)."""
        from humanoid_gait.live.foxglove_server import FoxgloveLive
        from humanoid_gait.live.live_node import LiveNode
        args = self.plan.args
        try:
            self.live = FoxgloveLive(port=args.live_port, host=args.live_host)
        except Exception as error:            # e.g. the port is taken: say so, end the run cleanly
            self.failure = f"live server on {args.live_host}:{args.live_port}: {error}"
            self._finish()
            return
        self.live_url = self.live.url          # the server's port reads 0 once it has stopped
        tick_period = float(self.plan.parameters["plant"].get("tick_period", 0.01))
        self.live_node = LiveNode(self.live, tick_period=tick_period)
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
    # --- end issue 7 --------------------------------------------------------------------------------

    def _compose(self) -> None:
        from humanoid_gait.nodes.computed_torque import ComputedTorqueNode
        from humanoid_gait.nodes.controller import ControllerNode
        from humanoid_gait.nodes.phase_selector import PhaseSelectorNode
        from humanoid_gait.nodes.plant import PlantNode
        from humanoid_gait.nodes.recorder import RecorderNode
        from humanoid_gait.nodes.reference_generator import ReferenceGeneratorNode
        from humanoid_gait.nodes.visualizer import VisualizerNode
        classes = {"plant": PlantNode, "phase_selector": PhaseSelectorNode,
                   "reference_generator": ReferenceGeneratorNode, "opc_controller": ControllerNode,
                   "computed_torque": ComputedTorqueNode, "recorder": RecorderNode,
                   VISUALIZER_NODE: VisualizerNode}
        for name in reversed(self.plan.node_names):       # recorder first, plant last
            node = classes[name](parameters=ros_parameter_values(self.plan.parameters[name]))
            self.nodes.append(node)
            self.executor.add_node(node)

    def _tune_real_time(self) -> None:
        """Real time: hold the CPUs' wake-up latency at 0 µs and run the loop's processes at
        SCHED_FIFO, each where permitted (humanoid_gait.realtime); say what was applied."""
        if not self.plan.tuned:
            return
        from humanoid_gait import realtime
        self._latency_fd, self.rt_tuning = realtime.tune(self.plan.rt_priority, self.plan.low_latency)
        self._say(f"real-time tuning: {realtime.describe(self.rt_tuning)}"
                  + (" for the plant and the stages" if self.rt_tuning["fifo_priority"] else ""))

    def _spawn(self) -> None:
        env = self.plan.environment()
        # with JIT kernels (no AOT build), compile (first run on a machine) or load them once here,
        # so the node processes load them from numba's cache instead of each compiling them at once
        from humanoid_gait import compiled
        t0 = time.perf_counter()
        backend = compiled.warm()
        self._say(f"core kernels: {backend}, ready in {time.perf_counter() - t0:.1f} s")
        group = None
        fifo = self.rt_tuning.get("fifo_priority", 0)
        from humanoid_gait.realtime import ENV_PRIORITY
        for name in reversed(self.plan.node_names):
            params = self.plan.write_parameter_file(name)
            log = open(self.plan.log_dir / f"{name}.log", "wb")
            cmd = [sys.executable, "-m", f"humanoid_gait.nodes.{name}", "--ros-args", "--params-file", str(params)]
            # the loop's processes take SCHED_FIFO themselves, once set up (nodes.base.run_node)
            child_env = dict(env, **{ENV_PRIORITY: str(fifo)}) if fifo and name in NODE_MODULES else env
            proc = subprocess.Popen(cmd, env=child_env, stdin=subprocess.DEVNULL, stdout=log,
                                    stderr=subprocess.STDOUT, process_group=0 if group is None else group,
                                    preexec_fn=_die_with_parent)
            log.close()
            group = proc.pid if group is None else group
            self.children[name] = proc
            self._say(f"started {name} (pid {proc.pid})")

    # handshake callbacks
    def _on_ready(self, msg) -> None:
        name = json.loads(msg.data).get("node")
        if name not in self.ready:
            self.ready.add(name)
            self.ready_s[name] = time.perf_counter() - self.wall_start
            if set(self.plan.node_names) <= self.ready:
                self._say(f"all {len(self.ready)} nodes ready after {time.perf_counter() - self.wall_start:.2f} s "
                          f"(domain {self.plan.domain_id}, {'composed' if self.plan.composed else 'processes'})")

    def _on_status(self, msg) -> None:
        status = json.loads(msg.data)
        now = time.perf_counter()
        if now - self.last_progress >= 1.0:
            self.last_progress = now
            from humanoid_gait.model.names import PHASES
            rate = status["tick"] / status["wall_s"] if status["wall_s"] > 0 else 0.0
            self._say(f"tick {status['tick']:6d}  t = {status['t']:7.2f} s  phase {PHASES[status['phase']]}  "
                      f"cycles {status['cycles']}  {rate:6.0f} ticks/s")

    def _on_report(self, msg) -> None:
        body = json.loads(msg.data)
        self.reports[body["node"]] = body
        self.faults.on_report(body)                 # faults: a node's failure (the plant's numerical one)
        final = "recorder" if self.plan.record else "plant"
        if body["node"] == "plant" and self.plant_report_at is None:
            self.plant_report_at = time.perf_counter()
        # without a recorder: wait (REPORT_GRACE at most, see _heartbeat) for every node's counts
        # faults: a dead or hung ("lost") node will not report
        if ((final in self.reports or final in self.faults.lost)
                and set(self.plan.node_names) - self.faults.lost <= set(self.reports)):
            self._finish()

    def _finish(self) -> None:
        if not self.done.done():
            self.done.set_result(True)

    def _heartbeat(self) -> None:
        now = time.perf_counter()
        if self.stop_requested and self.stop_deadline is None:
            self.stop_deadline = now + STOP_DEADLINE
            self._say(f"{self.stop_requested}: stopping the plant at the next tick boundary")
            self.stop_pub.publish(self.c.CONTROL_TYPE(data=json.dumps({"reason": self.stop_requested})))
        if self.signals >= 2 or (self.stop_deadline is not None and now > self.stop_deadline):
            self.failure = self.failure or "stopped before the graph ended cleanly"
            self._finish()
        self.faults.check(now)      # faults: a child died, a node hangs, abort and end deadlines
        if (not self.plan.record and self.plant_report_at is not None
                and now - self.plant_report_at > REPORT_GRACE):
            self._finish()          # no recorder: the plant's report ends the run; the rest had their grace
        missing = set(self.plan.node_names) - self.ready
        if missing and now - self.wall_start > self.plan.args.startup_timeout:
            self.failure = f"nodes not ready after {self.plan.args.startup_timeout} s: {sorted(missing)}"
            self._finish()

    def run(self) -> None:
        from humanoid_gait.nodes.base import spin_until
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
                self._say(f"{name} (pid {proc.pid}) did not exit in {EXIT_DEADLINE} s: killing it")
                proc.kill()
                proc.wait()
        for node in self.nodes:
            node.close()
            self.executor.remove_node(node)
            node.destroy_node()
        self._stop_live()
        if self._latency_fd is not None:
            os.close(self._latency_fd)          # releases the wake-up latency request
            self._latency_fd = None
        import rclpy
        self.executor.shutdown()
        self.node.destroy_node()
        rclpy.try_shutdown()

    def _say(self, text: str) -> None:
        if not self.plan.args.quiet:
            print(f"[bringup] {text}", flush=True)


try:
    import ctypes
    _LIBC = ctypes.CDLL("libc.so.6", use_errno=True)     # loaded before any fork
except OSError:
    _LIBC = None
PR_SET_PDEATHSIG = 1


def _die_with_parent() -> None:
    """Child set-up (between fork and exec): receive SIGTERM if bringup dies, so no node outlives it."""
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))


# --- summary ------------------------------------------------------------------------------------------
def summarise(plan: RunPlan, sup: Supervisor, wall: float) -> dict:
    from humanoid_gait.model.names import PHASES
    plant = sup.reports.get("plant", {})
    published: dict[str, int] = {}
    for name in ("plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque",
                 VISUALIZER_NODE):
        published.update(sup.reports.get(name, {}).get("published", {}))
    recorder = sup.reports.get("recorder", {})
    controller = sup.reports.get("opc_controller", {})
    summary = {
        "run_name": plan.run_name, "mode": "composed" if plan.composed else "processes",
        "domain_id": plan.domain_id, "ok": not sup.failure and bool(plant), "failure": sup.failure,
        "stop_reason": plant.get("stop_reason", sup.stop_requested),
        "ticks": plant.get("ticks", 0), "t_end": plant.get("t_end", 0.0), "cycles": plant.get("cycles", 0),
        "phases": [PHASES[p] for p, _ in plant.get("phase_runs", [])],
        "phase_runs": plant.get("phase_runs", []),
        "loop_wall_s": plant.get("wall_s", 0.0), "ticks_per_s": plant.get("ticks_per_s", 0.0),
        "real_time_factor": (plant.get("t_end", 0.0) / plant["wall_s"]) if plant.get("wall_s") else 0.0,
        "real_time": plant.get("real_time", False), "deadline_misses": plant.get("deadline_misses", 0),
        "start_lateness_s": plant.get("start_lateness_s"), "first_tick_s": plant.get("first_tick_s"),
        "wall_s": wall, "published": published,
        "ready_s": sup.ready_s,
        "nice": {n: r.get("nice") for n, r in sup.reports.items()},     # each node's process niceness
        "sched": {n: r.get("sched") for n, r in sup.reports.items()},   # and scheduling policy
        "rt_tuning": sup.rt_tuning or None,
        "pids": {name: proc.pid for name, proc in sup.children.items()},
        "exit_codes": {name: proc.returncode for name, proc in sup.children.items()},
        "lockstep_errors": {n: r.get("lockstep_errors", []) for n, r in sup.reports.items() if r.get("lockstep_errors")},
        "bag": recorder.get("bag") or (str(plan.bag_path) if plan.bag_path.exists() else None),
        "bag_bytes": recorder.get("bag_bytes"), "recorded": recorder.get("recorded"),
        "missing": recorder.get("missing"), "compression": recorder.get("compression"),
        # --- issue 4/7 ---
        "controller": controller.get("controller"), "controller_spec": controller.get("controller_spec"),
        "visualizer": plan.visualize, "visualizer_report": sup.reports.get(VISUALIZER_NODE),
        "live_url": getattr(sup, "live_url", None),
        "live_forwarded": dict(sup.live.counts) if sup.live is not None else None,
        # --- faults: rejected inputs per node and topic, faults seen, dead/hung nodes ---
        # in the plan's node order (plant first), not the order the reports happened to arrive in
        "rejected": {n: sup.reports[n]["rejected"] for n in _report_order(plan, sup) if sup.reports[n].get("rejected")},
        "rejections": {n: sup.reports[n]["rejections"] for n in _report_order(plan, sup)
                       if sup.reports[n].get("rejections")},
        **sup.faults.summary(),
        "bag_part": str(plan.bag_path) + ".part" if Path(str(plan.bag_path) + ".part").exists() else None,
    }
    if summary["bag"] and Path(summary["bag"]).exists():
        try:
            from humanoid_gait.bag.analyze import analyze_bag
            summary["analysis"] = analyze_bag(summary["bag"])
        except Exception as error:          # the summary must not hide the run's own result
            summary["analysis"] = {"error": repr(error)}
    return summary


def _report_order(plan: RunPlan, sup: Supervisor) -> list[str]:
    """The nodes that reported, in the plan's order (then any other reporter)."""
    names = [n for n in plan.node_names if n in sup.reports]
    return names + [n for n in sup.reports if n not in names]


def print_summary(s: dict) -> None:
    a = s.get("analysis") or {}
    lines = [
        f"run {s['run_name']} ({s['mode']}): {'ok' if s['ok'] else 'FAILED: ' + s['failure']}",
        f"  stopped: {s['stop_reason']}; {s['ticks']} ticks, t = {s['t_end']:.2f} s, {s['cycles']} gait cycles",
        f"  phases: {' '.join(s['phases'])}",
    ]
    if s.get("controller"):
        lines.append(f"  controller: {s['controller']} (spec {s.get('controller_spec')!r})")
    if "distance_m" in a:
        lines.append(f"  distance {a['distance_m']:.3f} m, speed {a['speed_m_s']:.3f} m/s (O1, x)")
    if "peak_torque_Nm" in a:
        peak = a["peak_torque_Nm"]
        lines.append("  peak |torque| N m: " + ", ".join(f"{k} {v:.1f}" for k, v in peak.items()))
    if "tracking_rms_m" in a:
        lines.append("  tracking RMS mm: " + ", ".join(f"{k} {1e3 * v:.2f}" for k, v in a["tracking_rms_m"].items()))
    lines.append(f"  wall {s['wall_s']:.2f} s (loop {s['loop_wall_s']:.2f} s), {s['ticks_per_s']:.0f} ticks/s, "
                 f"real-time factor {s['real_time_factor']:.2f}"
                 + (f", deadline misses {s['deadline_misses']}" if s["real_time"] else ""))
    late = s.get("start_lateness_s") or {}
    if s["real_time"] and late.get("n"):
        lines.append(f"  tick start lateness at the plant: p50 {1e3 * late['median']:.3f} ms, "
                     f"p99 {1e3 * late['p99']:.3f} ms, max {1e3 * late['max']:.3f} ms")
    if s.get("rt_tuning"):
        from humanoid_gait.realtime import describe
        lines.append(f"  real-time tuning: {describe(s['rt_tuning'])}")
    if s.get("rejected"):           # faults
        lines.append("  rejected input messages: " + "; ".join(
            f"{node} {sum(by_topic.values())} ({', '.join(f'{t} {n}' for t, n in by_topic.items())})"
            for node, by_topic in s["rejected"].items()))
    if s.get("lost"):
        lines.append(f"  ended (dead or hung): {', '.join(s['lost'])}")
    if s.get("bag_part"):
        lines.append(f"  bag not finalised: {s['bag_part']} (the recorder did not finish; "
                     f"humanoid_gait.bag.reader reads what it holds)")
    if s.get("bag"):
        total = sum((s.get("recorded") or {}).values())
        lines.append(f"  bag {s['bag']} ({s.get('bag_bytes') or 0} bytes, {total} messages, "
                     f"{s.get('compression')}); missing: {s.get('missing') or 'none'}")
    print("\n".join(lines), flush=True)


# --- faults: configuration checks before anything starts; exit codes ---------------------------------
EXIT_OK, EXIT_FAILED, EXIT_CONFIG = 0, 1, 2


def prepare_run(args: argparse.Namespace, overrides: dict[str, Any], files: list[str]) -> RunPlan:
    """The run plan, checked completely before any process starts (humanoid_gait.supervision): parameter
    files, node parameters and core keys with their overrides, the starting posture, the controller;
    then the run's ROS domain and bag are locked against parallel runs. Raises ConfigError/GaitError."""
    from humanoid_gait import supervision as sv
    sv.check_walker_config(args.walker_config)
    defaults = [config_dir() / NODE_PARAMETER_FILE]
    sv.check_parameter_files([f for f in defaults if f.is_file()] + list(files),
                             list(NODE_MODULES) + ["recorder", VISUALIZER_NODE])
    plan = RunPlan(args, overrides, files)
    sv.validate_plan(plan)
    note = sv.run_note(plan.run_name)
    sv.claim_domain(plan.domain_id, note)
    if plan.record:
        sv.claim_bag(plan.bag_path, note)
    return plan
# --- end faults ---------------------------------------------------------------------------------------


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    from humanoid_gait.config import ConfigError
    from humanoid_gait.errors import GaitError
    try:                                  # faults: a mistake stops the run here: exit 2, no child, no bag
        args, overrides, files = parse_args(argv)
        plan = prepare_run(args, overrides, files)
    except (ConfigError, GaitError, ValueError) as error:
        kind = "configuration error: " if isinstance(error, ConfigError) else ""
        print(f"bringup: {kind}{error}", file=sys.stderr, flush=True)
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
    except Exception as error:            # faults: never leave without ending the children and the bag
        import traceback
        traceback.print_exc()
        sup.failure = f"internal error in bringup: {error!r}"
    finally:
        sup.stop()
    summary = summarise(plan, sup, time.perf_counter() - wall)
    plan.summary_path.parent.mkdir(parents=True, exist_ok=True)
    plan.summary_path.write_text(json.dumps(summary, indent=2))
    if not args.quiet:
        print_summary(summary)
        print(f"[bringup] summary: {plan.summary_path}")
    return EXIT_OK if summary["ok"] else EXIT_FAILED


if __name__ == "__main__":
    sys.exit(main())
