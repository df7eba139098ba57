"""The summary metrics of a run, defined once: `humanoid_gait.sim`'s summary, `humanoid-gait analyze`
(analysis/metrics.py) and bringup's summary all compute them here, from per-tick rows (a Record's or a
bag's: t, phase, points, torques, ref_p, ref_dt; see runner/signals.py for the layout).

Tracking error. The reference tick j publishes is the desired value for the instant t_j + Delta t_j
(Delta t_j the OPC's prediction range). The error of an output at instant t_k is the actual value at
t_k minus the reference for t_k, the one published at t_j = t_k - Delta t_j in the same phase run. It
is compared over every tick at which the output is controlled and a reference for that instant exists:
the first Delta t of every phase (2 ticks in single support, 5 in double support at 100 Hz) has none
(a phase's reference starts at its first tick, Delta t ahead), and a reference of the previous phase
is for another path (entering double support re-initialises the joints; the controlled heel changes).
Outputs a phase does not control (heel x and y in double support) are not compared. The error array
is indexed by the publishing tick j; RMS and peak are over the compared ticks.

Distance, duration, speed. distance = x of O1 at the last tick - at the first; duration = t_last -
t_first (the time over which that distance is travelled); speed = distance / duration.

Peak torque. max over the recorded ticks of |T_j| per joint.

By law (a run that switched its control law, runner/switching.py; row `law` the index of the law
active at each tick): the same metrics over the ticks each law computed. A law's distance is the sum
over its stretches of x of O1 at the first tick after the stretch (the last tick for the final one)
- x at its first tick; its duration the same sum of times; a tracking error counts for the law that
published the reference (tick j), a torque for the law active at its tick.

Work. Joint power P_j = T_j thetad_j [W]; mechanical work W = int sum_j |P_j| dt and positive
work W+ = int sum_j max(P_j, 0) dt, by the trapezoidal rule over the recorded ticks.
Cost of transport COT = W+ / (m g d), d the forward travel of O1 (None unless d > 0).

Overall tracking RMS. sqrt of the mean square of every compared entry of the error array (all
outputs, all compared ticks): one figure of how well a run tracked its reference.
"""
from __future__ import annotations

import numpy as np

from ..dynamics.contact import summarize_contacts
from ..model.names import JOINT_NAMES
from ..model.phases import DOUBLE_SUPPORT_IDS, PHASES
from .signals import I_O1, REF_LABELS, actual_output_rows

DS_UNCONTROLLED = (3, 4)       # heel x, y: not controlled in double support (REF_LABELS indices)


def phase_runs(phase) -> list:
    """[(phase, first tick, end tick)] of consecutive equal phases (row indices)."""
    phase = np.asarray(phase).astype(int)
    if len(phase) == 0:
        return []
    starts = [0] + [k for k in range(1, len(phase)) if phase[k] != phase[k - 1]]
    ends = starts[1:] + [len(phase)]
    return [(int(phase[a]), a, b) for a, b in zip(starts, ends)]


def phase_sequence(phase) -> list:
    """Names of the phases in the order they were entered, e.g. ['LDS', 'LSS', ...]."""
    return [PHASES[p] for p, _, _ in phase_runs(phase)]


def tick_period(t) -> float:
    t = np.asarray(t, float)
    return float(np.median(np.diff(t))) if len(t) > 1 else 0.0


def double_support_mask(phase) -> np.ndarray:
    return np.isin(np.asarray(phase).astype(int), DOUBLE_SUPPORT_IDS)


def reference_mask(phase, ref_p) -> np.ndarray:
    """(N, 9) True where tick k's reference prescribes the output."""
    mask = np.isfinite(np.asarray(ref_p, float))
    ds = double_support_mask(phase)
    for j in DS_UNCONTROLLED:
        mask[ds, j] = False
    return mask


def tracking_errors(rows) -> np.ndarray:
    """(N, 9): row j = actual(t_j + Delta t_j) - ref_p[j] (the error at the instant tick j's reference
    is for); NaN where the output is not controlled or that instant is not a tick of the same phase run."""
    t = np.asarray(rows["t"], float)
    phase = np.asarray(rows["phase"]).astype(int)
    ref_p = np.asarray(rows["ref_p"], float)
    ref_dt = np.broadcast_to(np.asarray(rows["ref_dt"], float), t.shape)
    actual = actual_output_rows(rows["points"], phase)
    mask = reference_mask(phase, ref_p)
    err = np.full(ref_p.shape, np.nan)
    period = tick_period(t)
    if period <= 0.0:
        return err
    ticks = np.asarray(rows["tick"], np.int64) if "tick" in rows else np.rint(t / period).astype(np.int64)
    lead = np.where(np.isfinite(ref_dt), ref_dt, -1.0)           # no reference: no target
    for _, a, b in phase_runs(phase):
        target = ticks[a:b] + np.rint(lead[a:b] / period).astype(np.int64)
        at = np.searchsorted(ticks[a:b], target)
        found = (at < b - a) & (lead[a:b] >= 0.0)
        found[found] = ticks[a:b][at[found]] == target[found]
        j = a + np.flatnonzero(found)
        k = a + at[found]
        err[j] = np.where(mask[j], actual[k] - ref_p[j], np.nan)
    return err


def rms_peak(e: np.ndarray) -> dict:
    """{'rms', 'peak', 'n'} over the finite entries of e (None when there are none)."""
    e = np.asarray(e, float)
    e = e[np.isfinite(e)]
    if e.size == 0:
        return {"rms": None, "peak": None, "n": 0}
    return {"rms": float(np.sqrt(np.mean(e ** 2))), "peak": float(np.max(np.abs(e))), "n": int(e.size)}


def tracking_rms(rows) -> dict:
    """{label: RMS tracking error [m] (None when never compared)} over the whole run."""
    err = tracking_errors(rows)
    return {lab: rms_peak(err[:, j])["rms"] for j, lab in enumerate(REF_LABELS)}


def tracking_rms_overall(rows) -> float | None:
    """RMS [m] over every compared output and tick (None when nothing was compared)."""
    return rms_peak(tracking_errors(rows))["rms"]


def distance(rows) -> float:
    """Forward travel of O1 [m]: x at the last tick - x at the first."""
    pts = np.asarray(rows["points"], float)
    return float(pts[-1, I_O1, 0] - pts[0, I_O1, 0]) if len(pts) else 0.0


def duration(rows) -> float:
    """t_last - t_first [s]."""
    t = np.asarray(rows["t"], float)
    return float(t[-1] - t[0]) if len(t) > 1 else 0.0


def speed(rows) -> float | None:
    """distance / duration [m/s] (None for a run shorter than two ticks)."""
    d = duration(rows)
    return distance(rows) / d if d > 0 else None


def peak_torques(rows) -> dict:
    """{joint name: max |T| [N m]} over the recorded ticks."""
    peak = np.max(np.abs(np.asarray(rows["torques"], float)), axis=0)
    return {name: float(v) for name, v in zip(JOINT_NAMES, peak)}


def law_runs(law) -> list:
    """[(law index, first row, end row)] of consecutive ticks computed by one law."""
    return phase_runs(law)


def metrics_by_law(rows, laws) -> dict:
    """{law name: {ticks, duration_s, distance_m, speed_m_s, tracking_rms_m, peak_torque_Nm}} over the
    ticks each law computed (module docstring); rows need `law` (indices into `laws`)."""
    law = np.asarray(rows["law"]).astype(int)
    t = np.asarray(rows["t"], float)
    x = np.asarray(rows["points"], float)[:, I_O1, 0]
    err = tracking_errors(rows) if "ref_p" in rows and "ref_dt" in rows else None
    out = {}
    for i in sorted(set(law.tolist())):
        name = str(laws[i]) if 0 <= i < len(laws) else f"law {i}"
        mask = law == i
        dist = dur = 0.0
        for li, a, b in law_runs(law):
            if li == i:
                end = min(b, len(t) - 1)
                dist += float(x[end] - x[a])
                dur += float(t[end] - t[a])
        m = {"ticks": int(mask.sum()), "duration_s": dur, "distance_m": dist,
             "speed_m_s": dist / dur if dur > 0 else None}
        if err is not None:
            m["tracking_rms_m"] = {lab: v for j, lab in enumerate(REF_LABELS)
                                   if (v := rms_peak(err[mask, j])["rms"]) is not None}
        if "torques" in rows and len(rows["torques"]):
            peak = np.max(np.abs(np.asarray(rows["torques"], float)[mask]), axis=0)
            m["peak_torque_Nm"] = {n: float(v) for n, v in zip(JOINT_NAMES, peak)}
        out[name] = m
    return out


def joint_power(rows) -> np.ndarray:
    """(N, 12) P = T thetad [W]."""
    return np.asarray(rows["torques"], float) * np.asarray(rows["qd"], float)


def work_metrics(rows, mass: float, gravity: float, distance: float) -> dict:
    t = np.asarray(rows["t"], float)
    P = joint_power(rows)
    abs_j = np.trapezoid(np.abs(P), t, axis=0)
    pos_j = np.trapezoid(np.maximum(P, 0.0), t, axis=0)
    w_pos = float(pos_j.sum())
    cot = w_pos / (mass * gravity * distance) if distance > 0 and mass > 0 and gravity > 0 else None
    return {
        "mechanical_work_J": float(abs_j.sum()),
        "positive_work_J": w_pos,
        "mechanical_work_per_joint_J": dict(zip(JOINT_NAMES, map(float, abs_j))),
        "positive_work_per_joint_J": dict(zip(JOINT_NAMES, map(float, pos_j))),
        "cost_of_transport": cot,
    }


def run_summary(rows, body_weight: float | None = None, laws=None) -> dict:
    """The summary metrics every report shows (keys: phases; with two ticks or more distance_m,
    duration_s, speed_m_s; peak_torque_Nm; tracking_rms_m of the outputs compared at least once;
    with the contact rows and the body weight [N], contact: dynamics.contact.summarize_contacts; with a
    `law` row and the run's `laws` of which more than one was active, by_law: metrics_by_law)."""
    out = {"phases": phase_sequence(rows["phase"])}
    if len(rows["t"]) > 1:
        out.update(distance_m=distance(rows), duration_s=duration(rows), speed_m_s=speed(rows))
    if "torques" in rows and len(rows["torques"]):
        out["peak_torque_Nm"] = peak_torques(rows)
    if "ref_p" in rows and "ref_dt" in rows:
        out["tracking_rms_m"] = {lab: v for lab, v in tracking_rms(rows).items() if v is not None}
    if "contact" in rows and body_weight and len(rows["contact"]):
        out["contact"] = summarize_contacts(rows["phase"], rows["contact"], body_weight, PHASES)
    if laws and "law" in rows and len(set(np.asarray(rows["law"]).astype(int).tolist())) > 1:
        out["by_law"] = metrics_by_law(rows, laws)
    return out


def contact_lines(c: dict) -> str:
    """The contact summary as a few readable lines."""
    lines = [f"{c['feasible_fraction']:.1%} of {c['contact_ticks']} foot-ticks feasible, largest load change "
             f"{c['max_load_change_bw_per_tick']:.2f} BW/tick"]
    for name, p in c["per_phase"].items():
        lines.append(f"  {name}: CoP inside {p['cop_inside_fraction']:.0%}, feasible {p['feasible_fraction']:.0%}, "
                     f"margin >= {p['min_cop_margin_m'] * 1000:.0f} mm, friction <= {p['max_friction_demand']:.2f}, "
                     f"yaw <= {p['max_yaw_demand']:.2f}, normal >= {p['min_normal_force_bw']:.2f} BW")
    return "\n".join(lines)
