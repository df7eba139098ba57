#!/usr/bin/env python3
"""Run the humanoid_gait benchmark (same as `humanoid-gait bench`); see humanoid_gait/bench.py.

    python benchmarks/run_bench.py            # full bench (~3-5 min), table + bench-<time>.json
    python benchmarks/run_bench.py --quick    # smoke mode
    python benchmarks/run_bench.py --profile  # also cProfile the core tick
"""
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))   # a source checkout without install

from humanoid_gait.bench import main  # noqa: E402

if __name__ == "__main__":
    sys.exit(main())
