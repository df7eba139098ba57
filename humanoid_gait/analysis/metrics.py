"""Gait metrics from per-tick signal arrays.

Input: a mapping of per-tick arrays as `Record.rows` holds them (N ticks):
    t (N,) [s], phase (N,) ids 0..3, q, qd, qdd, u, torques (N, 12), ground (N, 2, 10)
    [fx fy fz mx my mz copx copy copz contact] per foot (left, right), points and
    point_velocities (N, 6, 3) (KEY_POINTS order), ref_p, ref_v (N, 9) in the layout
    O1 xyz, heel xyz, G1 xyz (NaN, or in double support heel x/y, where a phase controls
    nothing), ref_dt (N,) [s], loop_error (N,) [m]. Missing optional keys skip their metrics.

Tracking, distance, duration, speed and peak torques: humanoid_gait.runner.metrics (the one
definition, which sim and bringup's summary report too). 'heel' is the swing heel in single support
and the pivoting heel (z only) in double support.

Work and cost of transport: runner.metrics.work_metrics.

Steps. A step ends at each heel strike, the first tick of a double-support phase: step
length = x-advance of the new flat heel over the previous one, step time = time between the
two; cadence = 60 / mean step time [steps/min].
"""
from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from ..model.names import JOINT_NAMES, KEY_POINTS
from ..model.phases import PHASE, PHASES
from ..runner.metrics import (double_support_mask, duration, distance, joint_power, peak_torques,  # noqa: F401
                              phase_runs, reference_mask, rms_peak, speed, tick_period, tracking_errors,
                              work_metrics)
from ..runner.signals import REF_LABELS


def tracking_metrics(rows) -> dict:
    """RMS, peak and count of the tracking errors (runner.metrics) over the run and per support kind."""
    err = tracking_errors(rows)
    ds = double_support_mask(rows["phase"])
    out = {"all": {}, "single_support": {}, "double_support": {}}
    for j, lab in enumerate(REF_LABELS):
        out["all"][lab] = rms_peak(err[:, j])
        out["single_support"][lab] = rms_peak(err[~ds, j])
        out["double_support"][lab] = rms_peak(err[ds, j])
    return out


def step_metrics(rows) -> dict:
    t = np.asarray(rows["t"], float)
    pts = np.asarray(rows["points"], float)
    strikes = [(a, ph) for ph, a, _ in phase_runs(rows["phase"]) if PHASE[ph].double_support]
    x = np.array([pts[a, PHASE[ph].flat_heel, 0] for a, ph in strikes])
    ts = np.array([t[a] for a, _ in strikes])
    lengths, times = np.diff(x), np.diff(ts)
    return {
        "heel_strikes": len(strikes) - 1,          # the first DS is the start posture
        "step_lengths_m": lengths.tolist(),
        "step_length_m": float(lengths.mean()) if lengths.size else None,
        "step_times_s": times.tolist(),
        "cadence_steps_per_min": float(60.0 / times.mean()) if times.size else None,
    }


def phase_metrics(rows, last_run_complete: bool) -> dict:
    t = np.asarray(rows["t"], float)
    dt = tick_period(t)
    runs = phase_runs(rows["phase"])
    listed = []
    for i, (ph, a, b) in enumerate(runs):
        end = t[b] if b < len(t) else t[-1] + dt
        listed.append({"phase": PHASES[ph], "start_s": float(t[a]), "duration_s": float(end - t[a]),
                       "ticks": int(b - a), "complete": bool(b < len(t) or last_run_complete)})
    mean = {}
    for name in PHASES:
        d = [r["duration_s"] for r in listed if r["phase"] == name and r["complete"]]
        mean[name] = float(np.mean(d)) if d else None
    return {"sequence": listed, "mean_duration_s": mean}


def compute_metrics(rows, mass: float, gravity: float = 9.81,
                    last_run_complete: bool = True) -> dict:
    """Every metric of a run as a JSON-ready dict. `mass` is the walker's total mass m [kg];
    `last_run_complete`: whether the last phase run ended inside the recording (the in-process
    runner stops at a phase switch; a bag may be cut anywhere)."""
    t = np.asarray(rows["t"], float)
    travel = distance(rows)
    out = {
        "ticks": int(len(t)),
        "tick_period_s": tick_period(t),
        "duration_s": duration(rows),
        "distance_m": travel,
        "speed_m_s": speed(rows),
        "mass_kg": float(mass),
    }
    out["steps"] = step_metrics(rows)
    out["phases"] = phase_metrics(rows, last_run_complete)
    if "ref_p" in rows and "ref_dt" in rows:
        out["tracking_m"] = tracking_metrics(rows)
    if "torques" in rows:
        T = np.asarray(rows["torques"], float)
        peak = peak_torques(rows)
        out["torque_Nm"] = {n: {"rms": float(np.sqrt(np.mean(T[:, j] ** 2))), "peak": peak[n]}
                            for j, n in enumerate(JOINT_NAMES)}
        if "qd" in rows:
            out["work"] = work_metrics(rows, mass, gravity, travel)
    if "ground" in rows:
        g = np.asarray(rows["ground"], float)
        out["ground_peak_fz_N"] = {"left": float(g[:, 0, 2].max()), "right": float(g[:, 1, 2].max())}
    if "loop_error" in rows:
        ds = double_support_mask(rows["phase"])
        le = np.asarray(rows["loop_error"], float)[ds]
        out["loop_closure_error_m"] = {"max": float(le.max()) if le.size else 0.0,
                                       "rms": float(np.sqrt(np.mean(le ** 2))) if le.size else 0.0}
    return out


def jsonable(x):
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    if isinstance(x, (np.floating, float)):
        return float(x) if np.isfinite(x) else None
    if isinstance(x, np.integer):
        return int(x)
    return x


def write_metrics_json(metrics: dict, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(jsonable(metrics), indent=2) + "\n")
    return path


def column_names(key: str, shape: tuple) -> list:
    """CSV column names of one per-tick signal with trailing shape `shape`."""
    if shape == ():
        return [key]
    if key in ("q", "qd", "qdd", "u", "torques") and shape == (12,):
        return [f"{key}.{n}" for n in JOINT_NAMES]
    if key in ("points", "point_velocities") and shape == (6, 3):
        return [f"{key}.{p}.{a}" for p in KEY_POINTS for a in "xyz"]
    if key in ("ref_p", "ref_v", "tracking_error") and shape == (9,):
        return [f"{key}.{lab}" for lab in REF_LABELS]
    if key == "ground" and shape == (2, 10):
        cols = ("fx", "fy", "fz", "mx", "my", "mz", "copx", "copy", "copz", "contact")
        return [f"ground.{s}.{c}" for s in ("left", "right") for c in cols]
    return [f"{key}.{'.'.join(map(str, i))}" for i in np.ndindex(*shape)]


def write_ticks_csv(rows, path, reaction_labels=None) -> Path:
    """One row per tick, every signal flattened into named columns (phase also by name)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    n = len(rows["t"])
    header, blocks = [], []
    for key, val in rows.items():
        arr = np.asarray(val)
        if arr.ndim == 0 or arr.shape[0] != n or arr.dtype.kind not in "biuf":
            continue
        trailing = arr.shape[1:]
        if key == "reactions" and reaction_labels is not None and trailing == (len(reaction_labels),):
            names = [f"reactions.{lab}" for lab in reaction_labels]
        else:
            names = column_names(key, trailing)
        header += names
        blocks.append(arr.reshape(n, -1).astype(float))
        if key == "phase":
            header.append("phase_name")
            blocks.append(None)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(header)
        for k in range(n):
            row = []
            for blk in blocks:
                if blk is None:
                    row.append(PHASES[int(rows["phase"][k])])
                else:
                    row.extend(f"{v:.9g}" for v in blk[k])
            w.writerow(row)
    return path
