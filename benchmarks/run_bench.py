#!/usr/bin/env python3
"""Run the humanoid_gait benchmark from a checkout (same as `python -m benchmarks`).

    python benchmarks/run_bench.py            # full bench (~3-5 min), table + bench-<time>.json
    python benchmarks/run_bench.py --quick    # smoke mode
    python benchmarks/run_bench.py --profile  # also cProfile the core tick
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # the checkout, without an install

from benchmarks.cli import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
