"""What every section of the benchmark shares: the schema, the targets, statistics, the machine."""
from __future__ import annotations

import math
import os
import platform
import subprocess
import time
from importlib import metadata
from pathlib import Path

import numpy as np

from humanoid_gait.model.phases import is_double_support

REPO = Path(__file__).resolve().parents[1]          # the checkout the benchmark ships with
SCHEMA = "humanoid_gait.bench/1"
SECTIONS = ("core", "pinocchio", "ros", "realtime")
NS_PER_S = 1_000_000_000

# Targets (printed beside the figures, never asserted).
TARGET_CORE_TICK_S = 0.2e-3
TARGET_CORE_RTF = 50.0
TARGET_PINOCCHIO_RATIO = 10.0
TARGET_LOCKSTEP_RATIO = 1.5
TARGET_RT_MISSES = 0
TARGET_RT_P99_JITTER_S = 1.0e-3
TARGET_NODE_RSS_B = 150e6
TARGET_BAG_B_PER_SIM_S = 1e6


def tick_period(cfg: dict) -> float:
    """The graph's tick, s: the core's simulation.dt."""
    return float(cfg["simulation"]["dt"])


def support_kind(phase) -> str:
    """'DS' or 'SS': the figures are grouped by phase type."""
    return "DS" if is_double_support(phase) else "SS"


def stats(values) -> dict:
    """median, p95, p99, mean, max, n of a sample (seconds stay seconds)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {"n": 0, "median": None, "p95": None, "p99": None, "mean": None, "max": None}
    return {"n": int(v.size), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
            "p99": float(np.percentile(v, 99)), "mean": float(v.mean()), "max": float(v.max())}


def finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def json_safe(obj):
    """NaN/inf -> None, numpy scalars -> Python, keys -> str."""
    if isinstance(obj, dict):
        return {str(k): json_safe(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [json_safe(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def say(text: str) -> None:
    print(f"[bench] {text}", flush=True)


def cpu_idle_fraction(window: float = 1.0) -> float | None:
    """Share of CPU time idle over `window` s (/proc/stat): how quiet the machine was."""
    def sample():
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
        return sum(fields), fields[3] + fields[4]
    try:
        total0, idle0 = sample()
        time.sleep(window)                          # the measurement window (no synchronisation)
        total1, idle1 = sample()
    except (OSError, ValueError):
        return None
    return (idle1 - idle0) / (total1 - total0) if total1 > total0 else None


def _git_commit() -> str | None:
    try:
        head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=5)
        if head.returncode != 0:
            return None
        dirty = subprocess.run(["git", "-C", str(REPO), "status", "--porcelain", "--untracked-files=no"],
                               capture_output=True, text=True, timeout=5).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head.stdout.strip() + ("+dirty" if dirty else "")


def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "unknown"
    info = {
        "cpu_model": cpu, "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "platform": platform.platform(), "python": platform.python_version(), "numpy": np.__version__,
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "cpu_idle_at_start": cpu_idle_fraction(),
        "blas_threads": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")},
    }
    for dist, key in (("pin", "pinocchio"), ("ros-jazzy-rclpy", "rclpy"), ("rclpy", "rclpy")):
        if key in info:
            continue
        try:
            info[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    commit = _git_commit()
    if commit:
        info["git_commit"] = commit
    return info
