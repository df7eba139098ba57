"""`humanoid-gait` command line: `humanoid-gait bringup ...` (more subcommands to come)."""
from __future__ import annotations

import argparse
import sys


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    parser = argparse.ArgumentParser(prog="humanoid-gait", description="3-D humanoid gait simulation and control")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.add_parser("bringup", add_help=False, help="run the ROS 2 graph and record a bag (see bringup --help)")
    if not argv or argv[0] in ("-h", "--help"):
        parser.print_help()
        return 0 if argv else 2
    command, rest = argv[0], argv[1:]
    if command == "bringup":
        from humanoid_gait.bringup import main as bringup_main
        return bringup_main(rest)
    parser.error(f"unknown command {command!r}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
