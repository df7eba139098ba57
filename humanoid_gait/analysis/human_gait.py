"""The walker's gait beside normal adult walking (printed by `analyze`, never asserted).

Reference ranges of free-speed level walking of healthy adults, rounded, from
- J. Perry & J. M. Burnfield, *Gait Analysis: Normal and Pathological Function*, 2nd ed. (2010),
  ch. 1-2 and 4-7: speed 82 m/min (1.37 m/s), cadence 113 steps/min, stride 1.41 m, double support
  about 20 % of the cycle, sagittal ranges of motion hip ≈ 40°, knee ≈ 60°, ankle ≈ 30°;
- D. A. Winter, *Biomechanics and Motor Control of Human Movement*, 4th ed. (2009), and
  *The Biomechanics and Motor Control of Human Gait* (1991): the vertical ground reaction of a foot
  has two peaks of 1.1-1.3 body weights (BW) with a mid-stance trough of 0.7-0.8 BW; step length
  about 0.4 body heights.
Speed and step length scale with body size (Froude similarity): they are also given per height.
"""
from __future__ import annotations

import numpy as np

from ..model.names import JOINT_NAMES
from .metrics import compute_metrics, phase_runs

# figure -> (low, high) of normal adult walking; units in the name
NORMAL_ADULT_WALKING = {
    "speed_m_s": (1.2, 1.5),
    "speed_per_height_1_s": (0.7, 0.9),
    "step_length_m": (0.6, 0.8),
    "step_length_per_height": (0.37, 0.45),
    "cadence_steps_per_min": (100.0, 125.0),
    "double_support_fraction": (0.16, 0.24),
    "vertical_grf_peak_bw": (1.1, 1.3),
    "vertical_grf_midstance_bw": (0.7, 0.85),
    "hip_pitch_range_deg": (35.0, 50.0),
    "knee_range_deg": (55.0, 70.0),
    "ankle_pitch_range_deg": (25.0, 35.0),
}

SAGITTAL_JOINTS = {"hip_pitch": ("theta4", "theta5"), "knee": ("theta6", "theta7"),
                   "ankle_pitch": ("theta8", "theta9")}


def walker_figures(rows, mass: float, gravity: float, height: float, metrics: dict | None = None) -> dict:
    """The walker's values of the figures in NORMAL_ADULT_WALKING (None where a run is too short);
    `metrics`: the run's compute_metrics, when the caller has it already."""
    m = metrics if metrics is not None else compute_metrics(rows, mass, gravity)
    out = {"speed_m_s": m["speed_m_s"], "step_length_m": m["steps"]["step_length_m"],
           "cadence_steps_per_min": m["steps"]["cadence_steps_per_min"]}
    out["speed_per_height_1_s"] = out["speed_m_s"] / height if out["speed_m_s"] is not None else None
    out["step_length_per_height"] = (out["step_length_m"] / height
                                     if out["step_length_m"] is not None else None)
    phase = np.asarray(rows["phase"]).astype(int)
    ds = np.isin(phase, (0, 2))
    out["double_support_fraction"] = float(ds.mean()) if len(ds) else None
    q = np.asarray(rows["q"], float)
    for name, joints in SAGITTAL_JOINTS.items():
        cols = [JOINT_NAMES.index(j) for j in joints]
        out[f"{name}_range_deg"] = float(np.degrees(np.mean([np.ptp(q[:, c]) for c in cols])))
    weight = mass * gravity
    if "ground" in rows:
        g = np.asarray(rows["ground"], float)
        fz = np.where(g[:, :, 9] > 0, g[:, :, 2], np.nan) / weight
        out["vertical_grf_peak_bw"] = float(np.nanmax(fz)) if np.isfinite(fz).any() else None
        # mid-stance: the middle tenth of every single-support run, on its stance foot
        mids = []
        for ph, a, b in phase_runs(phase):
            if ph in (1, 3) and b - a >= 10:
                side = 0 if ph == 1 else 1
                c = (a + b) // 2
                mids.append(np.nanmin(fz[c - (b - a) // 20: c + (b - a) // 20 + 1, side]))
        out["vertical_grf_midstance_bw"] = float(np.mean(mids)) if mids else None
    return out


def comparison_rows(figures: dict) -> list[tuple[str, str, str, str]]:
    """(figure, walker, normal range, where the walker stands) rows for printing."""
    rows = []
    for key, (lo, hi) in NORMAL_ADULT_WALKING.items():
        v = figures.get(key)
        if v is None:
            rows.append((key, "-", f"{lo:g}-{hi:g}", ""))
            continue
        where = "within" if lo <= v <= hi else ("below" if v < lo else "above")
        rows.append((key, f"{v:.3g}", f"{lo:g}-{hi:g}", where))
    return rows


def comparison_text(figures: dict) -> str:
    lines = ["human-gait comparison (normal adult walking; printed, not asserted):"]
    for key, v, rng, where in comparison_rows(figures):
        lines.append(f"  {key:28s} {v:>8s}   normal {rng:12s} {where}")
    return "\n".join(lines)
