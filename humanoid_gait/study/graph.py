"""The ROS graph for a subset of a study's trials (run.graph_every: K runs every K-th trial through
`bringup` as well, with the trial's resolved config as its --walker-config): its summary's status,
cycles and exit code go into the trial's row beside the in-process ones."""
from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import yaml

GRAPH_TIMEOUT = 900.0        # wall s for one bringup run


def write_walker_config(cfg: dict, path: Path, header: str = "") -> Path:
    """A config as a ROS 2 parameter file bringup --walker-config (and load_config) reads."""
    text = yaml.safe_dump({"/**": {"ros__parameters": cfg}}, sort_keys=False, default_flow_style=None,
                          width=110)
    path.write_text((header + "\n" if header else "") + text)
    return path


def run_graph(cfg: dict, study, ctx) -> dict:
    length = ctx.run_length
    with tempfile.TemporaryDirectory(prefix="humanoid-gait-study-graph-") as tmp:
        walker = write_walker_config(cfg, Path(tmp) / "walker.yaml")
        summary = Path(tmp) / "summary.json"
        cmd = [sys.executable, "-m", "humanoid_gait.bringup", "--no-bag", "--no-viz", "--quiet",
               "--domain-id", "auto", "--walker-config", str(walker), "--summary-json", str(summary)]
        cmd += ["--seconds", str(length["duration"])] if length.get("duration") else \
            ["--cycles", str(length.get("cycles") or 2)]
        cmd += [str(a) for a in (study.run.get("graph_args") or [])]
        env = dict(os.environ, ROS_AUTOMATIC_DISCOVERY_RANGE="LOCALHOST")
        try:
            proc = subprocess.run(cmd, env=env, stdin=subprocess.DEVNULL, capture_output=True, text=True,
                                  timeout=GRAPH_TIMEOUT)
        except subprocess.TimeoutExpired:
            return {"graph_status": "error", "graph_reason": f"bringup did not end within {GRAPH_TIMEOUT:.0f} s"}
        if not summary.exists():
            tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-1:] or [""]
            return {"graph_status": "error", "graph_reason": f"bringup exited {proc.returncode}: {tail[0]}"}
        s = json.loads(summary.read_text())
    return {"graph_status": "ok" if s.get("ok") else "failed", "graph_reason": s.get("failure") or "",
            "graph_cycles": s.get("cycles"), "graph_exit_code": proc.returncode,
            "graph_wall_s": s.get("wall_s")}
