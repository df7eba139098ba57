"""`humanoid-gait` command line.

    humanoid-gait bringup [options] [key:=value ...]     run the ROS 2 graph, record a bag
    humanoid-gait replay BAG [--rate R] [--loop] [--topics T ...] [--live]
    humanoid-gait analyze BAG [--out DIR] [--no-gif]    figures, metrics, animation from the bag alone
    humanoid-gait compare BAG_A BAG_B [--out DIR]       side-by-side metrics and overlaid plots
    humanoid-gait bench [...]                           speed of the core and the graph
    humanoid-gait sweep STUDY.yaml [--engine ray]       a parameter study into one results table
    humanoid-gait tune STUDY.yaml                       Optuna tuning; writes the best config YAML
    humanoid-gait study-report RESULTS                  heat maps, Pareto front, history, summary
"""
from __future__ import annotations

import argparse
import importlib
import sys
from pathlib import Path

from humanoid_gait.version import package_version

COMMANDS = {
    "bringup": ("humanoid_gait.bringup", "run the ROS 2 graph and record a bag (see bringup --help)"),
    "replay": ("humanoid_gait.replay", "republish a bag on ROS 2 topics with its timing (and --live: Foxglove)"),
    "analyze": ("humanoid_gait.bag.report:analyze_main", "thesis figures, metrics JSON/CSV and gait.gif of a bag"),
    "compare": ("humanoid_gait.bag.report:compare_main", "compare the metrics and signals of two bags"),
    "bench": ("humanoid_gait.cli:bench_main", "benchmarks of the core and the ROS graph (from a source checkout)"),
    "sweep": ("humanoid_gait.study.sweep", "a parameter study (grid, random, Latin hypercube) into a results table"),
    "tune": ("humanoid_gait.study.tune", "tune parameters with Optuna for an objective with constraints"),
    "study-report": ("humanoid_gait.study.report", "figures and a Markdown summary of a sweep's or tune's results"),
}


def _entry(target: str):
    """The command's main function; its module is imported only when the command runs (start-up cost)."""
    module, _, attr = target.partition(":")
    return getattr(importlib.import_module(module), attr or "main")


def bench_main(argv: list[str]) -> int:
    """`humanoid-gait bench`: the benchmarks (benchmarks/ beside this package in a checkout; they are
    not installed with it)."""
    checkout = Path(__file__).resolve().parents[1]
    if not (checkout / "benchmarks" / "cli.py").is_file():
        print("humanoid-gait bench: the benchmarks ship with the source tree, not with the installed package: "
              "run `python -m benchmarks` in a checkout", file=sys.stderr)
        return 2
    sys.path.insert(0, str(checkout))          # benchmarks/ is importable once its checkout is on the path
    return _entry("benchmarks.cli")(argv)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="humanoid-gait", description="3-D humanoid gait simulation and control",
                                     epilog="COMMAND --help describes each command; exit codes: 0 ok, 1 the run "
                                            "failed, 2 a usage or configuration mistake (nothing started)")
    parser.add_argument("--version", action="version", version=f"%(prog)s {package_version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name, (_, help_text) in COMMANDS.items():
        sub.add_parser(name, add_help=False, help=help_text)
    if not argv or argv[0] in ("-h", "--help", "--version"):
        if argv and argv[0] == "--version":
            parser.parse_args(argv)               # prints the version and exits 0
        parser.print_help()
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command not in COMMANDS:
        parser.error(f"unknown command {command!r} (one of {', '.join(COMMANDS)})")
        return 2
    code = _entry(COMMANDS[command][0])(rest)
    return int(code or 0)


if __name__ == "__main__":
    sys.exit(main())
