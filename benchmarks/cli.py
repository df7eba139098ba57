"""The bench's command line: which sections run, with which settings, and where the results go."""
from __future__ import annotations

import argparse
import datetime
import json
import os
import resource
import shutil
import sys
import tempfile
import time
from pathlib import Path

import benchmarks
from humanoid_gait.config import load_config

from .common import SCHEMA, SECTIONS, json_safe, machine_info, say, tick_period
from .core import profile_core, run_core
from .graph_runs import bringup_available
from .pinocchio_compare import run_pinocchio
from .ros_sections import run_ros_sections
from .table import build_table, render_profile

DEFAULTS = {        # full / quick
    "cycles": (10, 1), "ros_seconds": (10.0, 1.0), "rt_seconds": (60.0, 3.0), "repeats": (2, 1),
    "core_passes": (3, 1),
    "startup_timeout": (60.0, 30.0), "rt_composed": (True, False),
}


def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--quick", action="store_true",
                        help="CI smoke mode: 1 gait cycle, 1 s lockstep runs, 3 s real time, 1 repeat")
    parser.add_argument("--output", "-o", default=None, help="JSON file (default bench-<time>.json here)")
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated subset of {','.join(SECTIONS)} (default all; "
                             "footprint comes with ros/realtime)")
    parser.add_argument("--cycles", type=int, default=None, help="core gait cycles (default 10, quick 1)")
    parser.add_argument("--ros-seconds", type=float, default=None,
                        help="simulated s per lockstep run (default 10, quick 1)")
    parser.add_argument("--rt-seconds", type=float, default=None, help="real-time run length, s (default 60, quick 3)")
    parser.add_argument("--rt-composed", action=argparse.BooleanOptionalAction, default=None,
                        help="also run the real-time mode with --composed (default: yes, quick: no)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="lockstep runs per set-up, the best kept (default 2, quick 1)")
    parser.add_argument("--core-passes", type=int, default=None,
                        help="passes of the in-process run; each tick's fastest is kept (default 3, quick 1)")
    parser.add_argument("--executor", choices=("events", "single"), default=None,
                        help="rclpy executor of the graph and the empty pipeline (default: $HUMANOID_GAIT_EXECUTOR "
                             "or events, as the nodes choose)")
    parser.add_argument("--startup-timeout", type=float, default=None, help="wall s for a graph to come up")
    parser.add_argument("--viz", action="store_true",
                        help="keep the visualizer node in the lockstep and real-time runs (default: --no-viz, the "
                             "six nodes the empty pipeline mirrors; one extra run measures the default graph)")
    parser.add_argument("--walker-config", default=None, help="core config file (default config/walker.yaml)")
    parser.add_argument("--profile", type=int, nargs="?", const=2, default=None, metavar="CYCLES",
                        help="also cProfile the core for CYCLES gait cycles (default 2) and print the hot spots")
    parser.add_argument("--work-dir", default=None, help="bags and logs (default: a temporary directory)")
    parser.add_argument("--keep", action="store_true", help="keep the work directory")
    return parser


def build_parser() -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(
        prog="humanoid-gait bench", description=benchmarks.__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter))


def _resolve(opts) -> None:
    i = 1 if opts.quick else 0
    for key, values in DEFAULTS.items():
        if getattr(opts, key) is None:
            setattr(opts, key, values[i])
    if opts.executor is None:
        opts.executor = os.environ.get("HUMANOID_GAIT_EXECUTOR", "events")


def run(opts) -> int:
    """The benchmark for parsed options (the `humanoid-gait bench` subcommand)."""
    _resolve(opts)
    sections = [s.strip() for s in opts.sections.split(",") if s.strip()]
    unknown = [s for s in sections if s not in SECTIONS + ("footprint",)]
    if unknown:
        print(f"bench: unknown section(s) {unknown}; expected {SECTIONS}", file=sys.stderr)
        return 2
    output = Path(opts.output or time.strftime("bench-%Y%m%d-%H%M%S.json"))
    cfg = load_config(opts.walker_config)
    res: dict = {"schema": SCHEMA, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
                 "quick": opts.quick, "sections": sections, "machine": machine_info(),
                 "settings": {k: getattr(opts, k) for k in ("cycles", "ros_seconds", "rt_seconds", "repeats",
                                                              "core_passes", "executor", "startup_timeout", "viz",
                                                              "rt_composed")}}
    wall0 = time.perf_counter()
    states: list = []
    if "core" in sections or "pinocchio" in sections:
        say(f"core: {opts.cycles} gait cycle(s) in-process")
        res["core"], states = run_core(cfg, opts.cycles, passes=opts.core_passes)
    if "pinocchio" in sections:
        say(f"pinocchio: {len(states)} states")
        res["pinocchio"] = run_pinocchio(cfg, states)
    if opts.profile:
        say(f"profile: cProfile over {opts.profile} gait cycle(s)")
        res["profile"] = profile_core(cfg, opts.profile)
    del states
    res["core_process_peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0
    want_ros = "ros" in sections or "realtime" in sections
    work = None
    if want_ros:
        available, reason = bringup_available()
        if not available:
            for key in ("ros", "realtime"):
                if key in sections:
                    res[key] = {"status": "skipped", "message": reason}
            res["footprint"] = {"notes": [f"ROS sections skipped: {reason}"]}
        else:
            work = Path(opts.work_dir or tempfile.mkdtemp(prefix="humanoid-gait-bench-")).resolve()
            work.mkdir(parents=True, exist_ok=True)
            run_ros_sections(opts, sections, work, res, tick_period(cfg))
    res["bench_wall_s"] = time.perf_counter() - wall0
    res["machine"]["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    table = build_table(res)
    res["table"] = table.rows
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(json_safe(res), indent=1, ensure_ascii=False))
    print(table.render())
    if res.get("profile"):
        print(render_profile(res["profile"]))
    print(f"\n[bench] {res['bench_wall_s']:.0f} s; results: {output}")
    if work is not None:
        failed = any(r.get("status") == "failed" for r in res.get("ros", {}).get("runs", []))
        failed |= any(res.get(k, {}).get("status") == "failed" for k in ("realtime", "realtime_composed"))
        if opts.keep or opts.work_dir or failed:
            print(f"[bench] bags and logs kept in {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    if argv[:1] == ["studies"]:               # the studies benchmark has options of its own
        from .studies import main as studies_main
        return studies_main(argv[1:])
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
