"""Cheap evaluators (run.evaluator) that check the study machinery without a walking run.

quadratic: objective = ((x - x0) / sx)^2 + ((y - y0) / sy)^2 of two config keys (options x, y: the keys;
x0, y0: the optimum; sx, sy: scales, default 1). With option gate_file and gate_from: trials with an
id >= gate_from wait until that file exists (a test holds a sweep there to interrupt it).
"""
from __future__ import annotations

import time
from pathlib import Path

from ..config import flatten


def quadratic(cfg: dict, ctx) -> dict:
    o = ctx.options
    flat = flatten(cfg)
    x, y = float(flat[o.get("x", "gait.speed_ss")]), float(flat[o.get("y", "gait.step_length")])
    gate = o.get("gate_file")
    if gate and ctx.trial >= int(o.get("gate_from", 0)):
        while not Path(gate).exists():          # released by whoever holds the study
            time.sleep(0.02)
    value = ((x - float(o.get("x0", 0.0))) / float(o.get("sx", 1.0))) ** 2 \
        + ((y - float(o.get("y0", 0.0))) / float(o.get("sy", 1.0))) ** 2
    wanted = ctx.run_length.get("cycles") or 1
    return {"status": "ok", "reason": "", "cycles": int(wanted), "cycles_wanted": wanted, "sustainable": True,
            "objective": value, "x": x, "y": y}
