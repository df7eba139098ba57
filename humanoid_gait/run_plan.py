"""bringup's options and its run plan: the command line (options, key:=value overrides, --ros-args),
the parameter files, and everything a run needs to know, resolved once (RunPlan)."""
from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml

try:
    from ament_index_python.packages import get_package_share_directory
except ImportError:                        # an install without ament: config/ is found by the other paths
    get_package_share_directory = None

from humanoid_gait.config import (ALLOW_UNTESTED, TESTED_HEIGHT, TESTED_MASS, ConfigError, flatten, parse_yaml,
                                  read_yaml_file)
from humanoid_gait.live.foxglove_server import DEFAULT_HOST as LIVE_DEFAULT_HOST
from humanoid_gait.live.foxglove_server import DEFAULT_PORT as LIVE_DEFAULT_PORT
from humanoid_gait.nodes.contract import CONTROLLER, RECORDER, STAGE_NODES, VISUALIZER
from humanoid_gait.runner.switching import parse_schedule
from humanoid_gait.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY
from humanoid_gait.options import OneLineParser, port_number, positive_seconds
from humanoid_gait.supervision import check_domain_id, claim_free_domain, default_domain_id
from humanoid_gait.version import package_version

PACKAGE_DIR = Path(__file__).resolve().parent
NODE_PARAMETER_FILE = "nodes.yaml"
EXTERNAL = "external"                      # controller:=external (docs/external_node.md)
RUN_NAME_FORMAT = "run-%Y%m%d-%H%M%S"      # then -<bringup's pid>
DESCRIPTION = "Start the humanoid_gait graph, run it for N gait cycles (or seconds), record a bag, print a summary."


def config_dir() -> Path:
    """config/ of a source checkout, else share/humanoid_gait/config of the install."""
    source = PACKAGE_DIR.parent / "config"
    if source.is_dir():
        return source
    try:
        return Path(get_package_share_directory("humanoid_gait")) / "config"
    except Exception:                       # not installed with ament (or no ament at all)
        return Path(sys.prefix) / "share" / "humanoid_gait" / "config"


def parse_value(text: str, key: str = "") -> Any:
    """A command-line parameter value, typed as ROS 2 types it (YAML, the one bounded loader)."""
    return parse_yaml(text, f"command-line parameter {key}:=") if text != "" else ""


def read_parameter_file(path: Path, node: str | None = None) -> dict[str, Any]:
    """Parameters of a ROS 2 parameter file that apply to `node` ('/**' then the node's own section)."""
    doc = read_yaml_file(path)
    params: dict[str, Any] = {}
    for scope in ("/**", "**", node, f"/{node}" if node else None, f"/**/{node}" if node else None):
        if scope and isinstance(doc.get(scope), dict):
            params.update(flatten(doc[scope].get("ros__parameters", {}) or {}))
    return params


def split_cli_overrides(items: list[str], remaps: list[str] | None = None) -> tuple[dict[str, Any], list[str]]:
    """`key:=value` items and `--ros-args -p key:=value --params-file f` into (overrides, files);
    `-r from:=to` / `--remap from:=to` (`__ns:=/ns` among them) are appended to `remaps` (a
    ConfigError without that list, or for a malformed rule)."""
    overrides, files, i = {}, [], 0
    while i < len(items):
        item = items[i]
        if item in ("--ros-args", "--"):
            i += 1
            continue
        if item in ("-r", "--remap"):
            rule = items[i + 1] if i + 1 < len(items) else ""
            if remaps is None:
                raise ConfigError(f"{item} {rule}: remaps go after --ros-args")
            remaps.append(check_remap(rule))
            i += 2
            continue
        if item in ("-p", "--param") and i + 1 < len(items):
            item = items[i + 1]
            i += 1
        elif item == "--params-file" and i + 1 < len(items):
            files.append(items[i + 1])
            i += 2
            continue
        if ":=" not in item:
            raise ConfigError(f"command-line parameter {item!r}: expected key:=value")
        key, value = item.split(":=", 1)
        overrides[key] = parse_value(value, key)
        i += 1
    return overrides, files


def check_remap(rule: str) -> str:
    """A ROS remap rule 'from:=to' (topic names, or __ns:=/namespace), checked; ConfigError otherwise."""
    source, sep, target = rule.partition(":=")
    if not sep or not source or not target:
        raise ConfigError(f"remap {rule!r}: expected from:=to (e.g. -r __ns:=/robot1 or "
                          f"-r /joint_states:=/x/joint_states)")
    if source == "__ns":
        if not re.fullmatch(r"(/[A-Za-z_][A-Za-z0-9_]*)+|/", target):
            raise ConfigError(f"remap {rule!r}: the namespace must be absolute, e.g. /robot1 "
                              f"(letters, digits, _; not starting with a digit)")
    elif source.startswith("__"):
        raise ConfigError(f"remap {rule!r}: only __ns and topic remaps apply to the whole graph")
    return rule


def domain_id_arg(text: str) -> int:
    """A --domain-id usable on this host (supervision.check_domain_id: 0..101 or 215..232 with Linux's
    default ephemeral ports)."""
    try:
        return check_domain_id(int(text))
    except ValueError as error:
        if isinstance(error, ConfigError):
            raise argparse.ArgumentTypeError(str(error).removeprefix("--domain-id ")) from None
        raise argparse.ArgumentTypeError(f"expected a ROS domain id, got {text!r}") from None


def domain_arg(text: str) -> int | str:
    """bringup's --domain-id: "auto" or domain_id_arg."""
    return text if text == "auto" else domain_id_arg(text)


def build_parser() -> argparse.ArgumentParser:
    p = OneLineParser(prog="humanoid-gait bringup", description=DESCRIPTION, raise_as=ConfigError,
                      formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    p.add_argument("--composed", action="store_true", help="run all nodes in this process (one executor)")
    p.add_argument("--cycles", type=int, default=None,
                   help="gait cycles to run (default 2; 0: no cycle limit, until --seconds, --max-ticks or a signal)")
    p.add_argument("--seconds", type=float, default=None, help="sim seconds to run instead of cycles")
    p.add_argument("--max-ticks", type=int, default=None, help="stop after this many ticks")
    p.add_argument("--real-time", action="store_true", help="pace the plant to the wall clock (100 Hz)")
    p.add_argument("--bag-dir", default="bags", help="directory of the recorded bag (default bags/)")
    p.add_argument("--run-name", default=None,
                   help="bag name without .mcap (default run-YYYYmmdd-HHMMSS-PID: start time and bringup's pid)")
    p.add_argument("--overwrite", action="store_true",
                   help="replace an existing bag of the same name (default: refuse to start)")
    p.add_argument("--no-bag", action="store_true",
                   help="run without the recorder; writes no file into --bag-dir (the summary is printed, and "
                        "written only to --summary-json; the nodes' logs go to a temporary directory)")
    p.add_argument("--walker-config", default=None, help="core config file (default config/walker.yaml)")
    p.add_argument(ALLOW_UNTESTED, action="store_true",
                   help=f"run a body outside the tested range ({TESTED_MASS[0]:g}-{TESTED_MASS[1]:g} kg, "
                        f"{TESTED_HEIGHT[0]:g}-{TESTED_HEIGHT[1]:g} m, gravity > 0); refused without it")
    p.add_argument("--params-file", action="append", default=[], help="extra ROS 2 parameter file")
    p.add_argument("--domain-id", type=domain_arg, default=None, metavar="ID",
                   help="ROS domain of the run, 0..101 or 215..232 with Linux's default ephemeral ports (default: "
                        "$ROS_DOMAIN_ID, else 0, as every ROS 2 tool); 'auto': "
                        "a free one in 1..101 that no other participant or bringup on this host uses")
    p.add_argument("--startup-timeout", type=positive_seconds, default=120.0, help="wall s to wait for every node to be ready (default 120)")
    p.add_argument("--summary-json", default=None,
                   help="where to write the summary (default <bag-dir>/<run-name>.summary.json; with --no-bag, "
                        "not written unless given)")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.add_argument("--no-viz", action="store_true", help="run without the visualizer node (/viz/*)")
    p.add_argument("--controller", default=None,
                   help="control law: opc (default), resolved_acceleration, package.module:Class, or an "
                        "entry-point name of group humanoid_gait.controllers (same as controller:=SPEC)")
    p.add_argument("--switch", action="append", default=[], metavar="TICK:LAW",
                   help="switch the control law to LAW at tick TICK (repeatable; requested on "
                        "/humanoid_gait/switch_controller before tick 0; runner/switching.py)")
    p.add_argument("--live", action="store_true",
                   help="serve the run over the Foxglove WebSocket protocol (implies --real-time)")
    p.add_argument("--live-port", type=port_number, default=LIVE_DEFAULT_PORT,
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
    p.add_argument("--on-intrusion", choices=("fail", "warn"), default="fail",
                   help="a foreign node publishing or subscribing on the run's topics: fail = end the run at "
                        "once with exit 1 naming it (default); warn = name it and go on (its messages are "
                        "ignored either way; docs/security.md)")
    p.add_argument("overrides", nargs="*", help="key:=value parameters (node or core config keys)")
    return p


def parse_args(argv: list[str]) -> tuple[argparse.Namespace, dict[str, Any], list[str]]:
    ros_args: list[str] = []
    if "--ros-args" in argv:
        cut = argv.index("--ros-args")
        argv, ros_args = argv[:cut], argv[cut:]
    args = build_parser().parse_args(argv)
    overrides, files = split_cli_overrides(list(args.overrides))
    args.ros_remaps = []
    more, ros_files = split_cli_overrides(ros_args, args.ros_remaps)
    overrides.update(more)
    return args, overrides, list(args.params_file) + files + ros_files


class RunPlan:
    """Everything a run needs to know, resolved once: parameters per node, paths, environment."""

    def __init__(self, args: argparse.Namespace, overrides: dict[str, Any], param_files: list[str]):
        self.args = args
        self.composed = args.composed
        # --ros-args -r: the namespace of every node (and of the handshake topics) and the topic remaps
        self.remaps = [r for r in getattr(args, "ros_remaps", []) if not r.startswith("__ns:=")]
        spaces = [r.split(":=", 1)[1] for r in getattr(args, "ros_remaps", []) if r.startswith("__ns:=")]
        self.namespace = spaces[-1] if spaces else "/"
        self.switches = parse_schedule(getattr(args, "switch", []) or [])
        self.record = not args.no_bag
        if args.domain_id == "auto":
            self.domain_id = claim_free_domain()
        else:
            self.domain_id = default_domain_id() if args.domain_id is None else args.domain_id
        self.run_name = args.run_name or time.strftime(RUN_NAME_FORMAT) + f"-{os.getpid()}"
        self.bag_dir = Path(args.bag_dir).resolve()
        self.bag_path = self.bag_dir / f"{self.run_name}.mcap"
        # without a bag nothing goes into the bag directory: the summary only where asked for, the
        # nodes' logs (and parameter files) into a temporary directory of this bringup's own
        self.summary_path = Path(args.summary_json) if args.summary_json else (
            self.bag_dir / f"{self.run_name}.summary.json" if self.record else None)
        self.log_dir = self.bag_dir / f"{self.run_name}.logs" if self.record else \
            Path(tempfile.gettempdir()) / f"humanoid_gait-{self.run_name}-{os.getpid()}.logs"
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
        self.visualize = not getattr(args, "no_viz", False)
        self.live = bool(getattr(args, "live", False))
        self.real_time = bool(args.real_time or (self.live and not getattr(args, "no_real_time", False)))
        if self.real_time:
            common["real_time"] = True
        common["expect_visualizer"] = self.visualize
        common["record_viz"] = self.visualize and self.record
        if getattr(args, "controller", None):
            common["controller"] = args.controller
        # real-time tuning (humanoid_gait.realtime): what is asked for; Supervisor.start decides
        tuning = getattr(args, "rt_tuning", None)
        self.tuned = self.real_time if tuning is None else bool(tuning)
        self.rt_priority = 0 if not self.tuned else (
            DEFAULT_RT_PRIORITY if args.rt_priority is None else int(args.rt_priority))
        self.low_latency = self.tuned and not getattr(args, "no_low_latency", False)
        common["expect_recorder"] = self.record
        common["bag_path"] = str(self.bag_path)
        self.node_names = list(STAGE_NODES) + ([VISUALIZER] if self.visualize else []) \
            + ([RECORDER] if self.record else [])
        self.parameters: dict[str, dict[str, Any]] = {}
        for node in self.node_names:
            params: dict[str, Any] = {}
            for f in self.files:
                params.update(read_parameter_file(f, node))
            params.update(common)
            params.update(overrides)
            self.parameters[node] = params
        controller = self.parameters[CONTROLLER]
        # controller:=external: the graph waits for a node of the user's named opc_controller
        self.external_controller = str(controller.get("controller", "")) == EXTERNAL
        if self.switches:
            built = [s.strip() for s in str(controller.get("switch_laws", "")).split(",") if s.strip()]
            controller["switch_laws"] = ",".join(dict.fromkeys(built + [r.law for r in self.switches]))
            controller["switch_requests"] = len(self.switches)

    @property
    def started_nodes(self) -> list[str]:
        """The nodes bringup starts (all but an external controller)."""
        return [n for n in self.node_names if not (n == CONTROLLER and self.external_controller)]

    def ros_arguments(self) -> list[str]:
        """The ROS arguments every node of the run gets (after --ros-args): its namespace and the
        remaps. In a namespace, rclpy's time source (which subscribes to the absolute /clock) is
        remapped to the run's clock."""
        out: list[str] = []
        if self.namespace != "/":
            out += ["-r", f"__ns:={self.namespace}", "-r", f"/clock:={self.namespace}/clock"]
        for rule in self.remaps:
            out += ["-r", rule]
        return out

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
        # "/**/node": the node's section in whatever namespace it runs (-r __ns:=...)
        path.write_text(yaml.safe_dump({f"/**/{node}": {"ros__parameters": ros_parameter_values(self.parameters[node])}},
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


