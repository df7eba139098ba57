"""The thesis's result figures (Özyurt 2005, Figs. 5.1-5.18) from per-tick signal arrays.

    paths = write_figures(rows, model, "/tmp/figs")

`rows` as in metrics.py (Record.rows, or the same arrays from a bag); `model` the WalkerModel
(body lengths for the stick figures, d_foot for the foot outline). Files:

    fig5_01_O1_trajectory.png       O1 reference vs actual, x y z       (Fig. 5.1)
    fig5_02_G1_trajectory.png       G1 reference vs actual, x y z       (Fig. 5.2)
    fig5_03_side_view.png           stick-figure snapshots, x-z plane   (Fig. 5.3)
    fig5_04_front_view.png          stick-figure snapshots, y-z plane   (Fig. 5.4)
    fig5_05_right_leg_joint_angles.png, fig5_06_left_leg_joint_angles.png   (Figs. 5.5, 5.6)
    fig5_07 ... fig5_14             joint torques of one leg in one phase    (Figs. 5.7-5.14)
    fig5_15 ... fig5_18             ground reaction forces in one phase      (Figs. 5.15-5.18)
    fig_contact.png                 support areas, CoP margins, friction / yaw demands, loads (bags with /plant/contact)

Like the thesis, the per-phase torque and ground-force figures show the phase's occurrence
in the second gait cycle (the first starts from rest); with fewer cycles, the last one.
References are drawn at the time they are meant for, t + Delta t.
"""
from __future__ import annotations

import contextvars
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Polygon  # noqa: E402

from ..control.opc import root_origin_from_points  # noqa: E402
from ..dynamics.contact import rectangle_from_row  # noqa: E402
from ..dynamics.kinematics import ChainKinematics  # noqa: E402
from ..model.names import JOINT_LABELS, JOINT_NAMES, KEY_POINTS  # noqa: E402
from ..model.phases import PHASE, PHASES, SIDES  # noqa: E402
from .metrics import phase_runs, reference_mask  # noqa: E402

SIDE_COLOURS = {"left": "tab:blue", "right": "tab:red"}
PHASE_COLOURS = {0: "#d9e8f5", 1: "#ffffff", 2: "#f8dede", 3: "#ffffff"}
"""Foot breadth as a fraction of body height h (anthropometric foot breadth ~0.055 h,
Drillis-Contini); only drawn, the model's foot has no width."""
LEG_JOINTS = {"left": (2, 4, 6, 8, 10, 12), "right": (3, 5, 7, 9, 11, 13)}
FOOT_BODY = {"left": 10, "right": 11}
DPI = 110

# Figures 5.7-5.14: (figure number, leg, phase) in the thesis's order.
TORQUE_FIGURES = ((7, "left", 0), (8, "right", 0), (9, "left", 2), (10, "right", 2),
                  (11, "left", 1), (12, "right", 1), (13, "left", 3), (14, "right", 3))
GRF_FIGURES = ((15, 0), (16, 1), (17, 2), (18, 3))


# -- stick figure -----------------------------------------------------------------------
def trunk_length(model) -> float:
    """Drawn HAT length above O1: body height minus the leg (thigh + shank + ankle height)."""
    p = model.params
    return p.height - (p.a_thigh + p.a_shank + p.a_ankle)


def skeleton(model, phase, q, points) -> dict:
    """Segment polylines {name: (k, 3) array [m]} of the walker at joint angles q in `phase`.

    The chain is walked from the flat foot, whose ankle follows from its heel among the key
    `points` (opc.root_origin_from_points). Segments: hat (O1 to the drawn top of the trunk,
    through G1), pelvis (hip to hip), {left,right}_{thigh,shank} and {left,right}_foot (the
    sagittal triangle ankle - heel - toe joint - ankle).
    """
    p = model.params
    chain = model.chain(phase)
    kin = ChainKinematics(model, chain, q, None, root_origin_from_points(model, phase, points))
    o1 = kin.origin(1)
    top = kin.point(1, (0.0, 0.0, trunk_length(model)))
    seg = {"hat": np.array([o1, top])}
    hips = {}
    for side, (hip, thigh, shank, ankle, foot, _toe) in LEG_JOINTS.items():
        hips[side] = kin.origin(hip)
        knee = kin.origin(shank)
        ank = kin.origin(ankle)
        heel = kin.point(foot, (0.0, 0.0, -p.a_ankle))
        toe = kin.point(foot, (p.d_foot, 0.0, -p.a_ankle))
        seg[f"{side}_thigh"] = np.array([hips[side], knee])
        seg[f"{side}_shank"] = np.array([knee, ank])
        seg[f"{side}_foot"] = np.array([ank, heel, toe, ank])
    seg["pelvis"] = np.array([hips["left"], hips["right"]])
    return seg


def segment_colour(name: str) -> str:
    for side, c in SIDE_COLOURS.items():
        if name.startswith(side):
            return c
    return "k"


def snapshot_ticks(t, interval: float) -> np.ndarray:
    """Tick indices about `interval` seconds apart, always including the last tick."""
    t = np.asarray(t, float)
    picks, next_t = [], t[0]
    for k, tk in enumerate(t):
        if tk >= next_t - 1e-9:
            picks.append(k)
            next_t = tk + interval
    if picks[-1] != len(t) - 1:
        picks.append(len(t) - 1)
    return np.array(picks)


# -- helpers ------------------------------------------------------------------------------
def shade_phases(ax, t, phase, label=True):
    """Double-support intervals shaded (LDS blue, RDS red), phase names on top."""
    dt = float(np.median(np.diff(t))) if len(t) > 1 else 0.01
    for ph, a, b in phase_runs(phase):
        t0, t1 = t[a], (t[b] if b < len(t) else t[-1] + dt)
        if PHASE[ph].double_support:
            ax.axvspan(t0, t1, color=PHASE_COLOURS[ph], zorder=0, lw=0)
        if label:
            ax.text(0.5 * (t0 + t1), 1.0, PHASES[ph], transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=7, color="0.35")


def occurrence(phase, which_phase: int, cycle: int = 2):
    """(a, b) tick range of `which_phase` in gait cycle `cycle` (1-based), else its last run."""
    runs = [(a, b) for ph, a, b in phase_runs(phase) if ph == which_phase]
    if not runs:
        return None
    return runs[cycle - 1] if len(runs) >= cycle else runs[-1]


# (t [s], tick, why) of a failed run's end while write_figures draws (None: the run ended well)
_RUN_END: contextvars.ContextVar = contextvars.ContextVar("run_end", default=None)


def mark_run_end(fig, end) -> None:
    """A failed run's end on every time axis of `fig` (a red line at its last tick) and why, below."""
    t_end, tick, why = end
    timed = [ax for ax in fig.axes if ax.get_xlabel().startswith("t [s]")]
    for ax in fig.axes:
        if any(ax is a or ax.get_shared_x_axes().joined(ax, a) for a in timed):
            lo, hi = ax.get_xlim()
            if lo <= t_end <= hi + 0.05 * (hi - lo):
                ax.axvline(t_end, color="tab:red", lw=1.2, ls="--", zorder=5)
    fig.text(0.01, 0.003, f"run failed after tick {tick} (t = {t_end:.2f} s): {' '.join(why.split())}"[:160],
             color="tab:red", fontsize=8, ha="left", va="bottom")


def _save(fig, path: Path) -> Path:
    if _RUN_END.get() is not None:
        mark_run_end(fig, _RUN_END.get())
    fig.savefig(path, dpi=DPI)
    plt.close(fig)
    return path


def reference_at_target(rows, j):
    """(times, values) of reference column j, placed at t + Delta t; NaN where not prescribed."""
    t = np.asarray(rows["t"], float)
    ref = np.asarray(rows["ref_p"], float)[:, j].copy()
    ref[~reference_mask(rows["phase"], rows["ref_p"])[:, j]] = np.nan
    return t + np.asarray(rows["ref_dt"], float), ref


# -- figures ------------------------------------------------------------------------------
def trajectory_figure(rows, point: str, number: int, path: Path) -> Path:
    t = np.asarray(rows["t"], float)
    pts = np.asarray(rows["points"], float)
    i = KEY_POINTS.index(point)
    j0 = {"O1": 0, "G1": 6}[point]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for a, ax in enumerate(axes):
        shade_phases(ax, t, rows["phase"], label=(a == 0))
        tr, ref = reference_at_target(rows, j0 + a)
        ax.plot(tr, ref, "--", color="tab:orange", lw=1.4, label="reference (at t + Δt)")
        ax.plot(t, pts[:, i, a], color="k", lw=1.0, label="actual")
        ax.set_ylabel(f"{'xyz'[a]} of {point} [m]")
        ax.grid(alpha=0.3)
        if a > 0:                         # keep millimetre deviations readable
            vals = np.concatenate([pts[:, i, a], ref[np.isfinite(ref)]])
            lo, hi = vals.min(), vals.max()
            pad = max(0.2 * (hi - lo), 2e-3)
            ax.set_ylim(lo - pad, hi + pad)
    axes[0].legend(loc="upper left", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 5.{number}  Trajectory of point {point}")
    fig.tight_layout()
    return _save(fig, path)


def stick_figure(rows, model, view: str, path: Path, interval: float = 0.1,
                 max_snapshots: int = 24, per_row: int = 12) -> Path:
    """Snapshots every `interval` s (fewer if there would be more than `max_snapshots`), as
    film strips of `per_row`: snapshot i is centred on its own O1 and shifted by i times a
    spacing (0.55 m side, 0.5 m front), so every posture stays readable; time and phase are
    written under each. view 'side' (x-z, walking to the right) or 'front' (y-z, seen from
    the front: the walker's left on the right)."""
    t = np.asarray(rows["t"], float)
    duration = t[-1] - t[0]
    interval = max(interval, duration / max(max_snapshots - 1, 1))
    ticks = snapshot_ticks(t, interval)
    h_axis = 0 if view == "side" else 1
    sign = 1.0        # seen from +x (front), +y (the walker's left) is on the right
    spacing = 0.55 if view == "side" else 0.5
    o1 = KEY_POINTS.index("O1")
    n_rows = int(np.ceil(len(ticks) / per_row))
    height = model.params.height
    fig, axes = plt.subplots(n_rows, 1, figsize=(12, 3.1 * n_rows + 0.5), squeeze=False)
    for m, k in enumerate(ticks):
        ax = axes[m // per_row, 0]
        col = m % per_row
        pts = np.asarray(rows["points"][k], float)
        shift = col * spacing - sign * pts[o1, h_axis]
        seg = skeleton(model, int(rows["phase"][k]), rows["q"][k], pts)
        for name, line in seg.items():
            ax.plot(sign * line[:, h_axis] + shift, line[:, 2], color=segment_colour(name), lw=1.4)
        g1 = pts[KEY_POINTS.index("G1")]
        ax.plot(sign * g1[h_axis] + shift, g1[2], "o", ms=3, color="k")
        ax.text(col * spacing, -0.05, f"{t[k]:.2f} s", ha="center", va="top", fontsize=8)
        ax.text(col * spacing, -0.16, PHASES[int(rows["phase"][k])], ha="center", va="top",
                fontsize=8, color="0.3")
    for ax in axes[:, 0]:
        ax.axhline(0.0, color="0.4", lw=1.2)
        ax.set_xlim(-0.5 * spacing, (per_row - 0.5) * spacing)
        ax.set_ylim(-0.28, height + 0.05)
        ax.set_aspect("equal")
        ax.set_xticks([])
        ax.set_ylabel("z [m]")
    ax = axes[0, 0]
    ax.plot([], [], color=SIDE_COLOURS["left"], label="left leg")
    ax.plot([], [], color=SIDE_COLOURS["right"], label="right leg")
    ax.plot([], [], "ko", ms=3, label="G1")
    ax.legend(loc="upper right", fontsize=8, ncol=3)
    number, name = (3, "Side") if view == "side" else (4, "Front")
    plane = "x forward, to the right" if view == "side" else "y-z, walker's left on the right"
    travel = rows["points"][-1][o1][0] - rows["points"][0][o1][0]
    fig.suptitle(f"Fig. 5.{number}  {name} view ({plane}): snapshots every {interval:.2f} s, "
                 f"each centred on its O1 (O1 travels {travel:.2f} m)", fontsize=10)
    fig.tight_layout()
    return _save(fig, path)


def joint_angle_figure(rows, side: str, number: int, path: Path) -> Path:
    t = np.asarray(rows["t"], float)
    q = np.asarray(rows["q"], float)
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for ax, k in zip(axes.T.ravel(), LEG_JOINTS[side]):
        shade_phases(ax, t, rows["phase"], label=False)
        ax.plot(t, q[:, k - 2], color=SIDE_COLOURS[side], lw=1.2)
        ax.set_title(f"θ{k}  {JOINT_LABELS[f'theta{k}'].replace('_', ' ')}", fontsize=9)
        ax.set_ylabel("[rad]")
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"Fig. 5.{number}  {side.capitalize()} leg joint angles "
                 "(shaded: double support, LDS blue, RDS red)")
    fig.tight_layout()
    return _save(fig, path)


def joint_torque_figure(rows, side: str, phase: int, number: int, path: Path,
                        cycle: int = 2) -> Path | None:
    span = occurrence(rows["phase"], phase, cycle)
    if span is None or "torques" not in rows:
        return None
    a, b = span
    t = np.asarray(rows["t"], float)[a:b]
    T = np.asarray(rows["torques"], float)[a:b]
    fig, axes = plt.subplots(3, 2, figsize=(10, 7), sharex=True)
    for ax, k in zip(axes.T.ravel(), LEG_JOINTS[side]):
        ax.plot(t, T[:, k - 2], color=SIDE_COLOURS[side], lw=1.2, marker=".", ms=3)
        ax.set_title(f"T{k}  {JOINT_LABELS[f'theta{k}'].replace('_', ' ')}", fontsize=9)
        ax.set_ylabel("[N m]")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    fig.suptitle(f"Fig. 5.{number}  {side.capitalize()} leg joint torques in {PHASES[phase]} "
                 f"({t[0]:.2f}-{t[-1]:.2f} s)")
    fig.tight_layout()
    return _save(fig, path)


def ground_force_figure(rows, phase: int, number: int, path: Path, cycle: int = 2) -> Path | None:
    span = occurrence(rows["phase"], phase, cycle)
    if span is None or "ground" not in rows:
        return None
    a, b = span
    t = np.asarray(rows["t"], float)[a:b]
    g = np.asarray(rows["ground"], float)[a:b]
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for c, ax in enumerate(axes):
        for i, side in enumerate(("left", "right")):
            f = np.where(g[:, i, 9] > 0, g[:, i, c], np.nan)
            if np.isfinite(f).any():
                ax.plot(t, f, color=SIDE_COLOURS[side], lw=1.2, marker=".", ms=3,
                        label=f"{side} foot")
        ax.set_ylabel(f"F{'xyz'[c]} [N]")
        ax.axhline(0.0, color="0.6", lw=0.6)
        ax.grid(alpha=0.3)
        ax.legend(loc="best", fontsize=8)
    axes[-1].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 5.{number}  Ground reaction forces in {PHASES[phase]} "
                 f"({t[0]:.2f}-{t[-1]:.2f} s)")
    fig.tight_layout()
    return _save(fig, path)


def contact_figure(rows, path: Path, body_weight: float) -> Path | None:
    """The feet's contact conditions (the recorded /plant/contact rows, dynamics/contact.py): a top view
    of every support area (drawn at the first tick of each phase) with the CoP of each contact tick,
    green where the contact holds and red where it does not; then per foot over time the CoP margin to
    the nearest edge, the friction and yaw-torque demands (1 = the bound) and the normal force."""
    if "contact" not in rows:
        return None
    c = np.asarray(rows["contact"], float)
    t = np.asarray(rows["t"], float)
    phase = np.asarray(rows["phase"]).astype(int)
    fig, axes = plt.subplots(4, 1, figsize=(11, 12), gridspec_kw={"height_ratios": [1.3, 1, 1, 1]})
    top = axes[0]
    for _, a, _ in phase_runs(phase):
        for i, side in enumerate(SIDES):
            if np.isfinite(c[a, i, 0]):
                corners = rectangle_from_row(c[a, i]).corners()[:, :2]
                top.add_patch(Polygon(corners, closed=True, fill=False, ec=SIDE_COLOURS[side], lw=1.0))
    for i in range(2):
        m = np.isfinite(c[:, i, 0])
        ok = m & (c[:, i, 6] == 0)
        bad = m & (c[:, i, 6] > 0)
        top.plot(c[ok, i, 1], c[ok, i, 2], ".", ms=3, color="tab:green", label="CoP, feasible" if i == 0 else None)
        top.plot(c[bad, i, 1], c[bad, i, 2], ".", ms=3, color="tab:red", label="CoP, infeasible" if i == 0 else None)
    top.set_aspect("equal")
    top.autoscale_view()
    top.set_xlabel("x [m]")
    top.set_ylabel("y [m] (left +)")
    top.set_title("support areas (blue left, red right) and centres of pressure, top view", fontsize=9)
    top.legend(loc="upper left", fontsize=7)
    top.grid(alpha=0.3)
    panels = ((axes[1], 3, 1000.0, "CoP margin [mm] (< 0: outside)", 0.0),
              (axes[2], None, 1.0, "demand (friction -, yaw --) [1 = bound]", 1.0),
              (axes[3], 0, 1.0 / body_weight, "normal force [BW]", None))
    for ax, col, scale, label, line in panels:
        shade_phases(ax, t, phase, label=ax is axes[1])
        for i, side in enumerate(SIDES):
            if col is None:
                ax.plot(t, np.minimum(c[:, i, 4], 3.0), "-", color=SIDE_COLOURS[side], lw=1, label=f"{side} friction")
                ax.plot(t, np.minimum(c[:, i, 5], 3.0), "--", color=SIDE_COLOURS[side], lw=1, label=f"{side} yaw")
            else:
                ax.plot(t, c[:, i, col] * scale, color=SIDE_COLOURS[side], lw=1.2, label=side)
        if line is not None:
            ax.axhline(line, color="k", lw=0.8)
        ax.set_ylabel(label, fontsize=8)
        ax.legend(loc="upper right", fontsize=7, ncol=4)
        ax.grid(alpha=0.3)
    axes[2].set_ylim(0.0, 3.05)
    axes[3].set_xlabel("t [s]")
    fig.suptitle("Contact with the ground: support areas, CoP margins, friction and yaw demands, loads")
    fig.tight_layout()
    return _save(fig, path)


def write_figures(rows, model, outdir, cycle: int = 2, snapshot_interval: float = 0.1,
                  progress=None, end=None) -> dict:
    """Write every figure into `outdir`; returns {name: path}. progress(done, total). `end`: (t, tick,
    why) of a failed run (humanoid_gait.bag.rows.BagRun.end_mark), marked on every time axis; the
    figures of a phase the run never reached are left out."""
    out = Path(outdir)
    out.mkdir(parents=True, exist_ok=True)
    jobs = [
        ("fig5_01_O1_trajectory", lambda p: trajectory_figure(rows, "O1", 1, p)),
        ("fig5_02_G1_trajectory", lambda p: trajectory_figure(rows, "G1", 2, p)),
        ("fig5_03_side_view", lambda p: stick_figure(rows, model, "side", p, snapshot_interval)),
        ("fig5_04_front_view", lambda p: stick_figure(rows, model, "front", p, snapshot_interval)),
        ("fig5_05_right_leg_joint_angles", lambda p: joint_angle_figure(rows, "right", 5, p)),
        ("fig5_06_left_leg_joint_angles", lambda p: joint_angle_figure(rows, "left", 6, p)),
    ]
    for num, side, ph in TORQUE_FIGURES:
        jobs.append((f"fig5_{num:02d}_{side}_leg_torques_{PHASES[ph]}",
                     lambda p, s=side, f=ph, n=num: joint_torque_figure(rows, s, f, n, p, cycle)))
    for num, ph in GRF_FIGURES:
        jobs.append((f"fig5_{num:02d}_ground_forces_{PHASES[ph]}",
                     lambda p, f=ph, n=num: ground_force_figure(rows, f, n, p, cycle)))
    jobs.append(("fig_contact", lambda p: contact_figure(rows, p, model.params.weight)))
    paths = {}
    token = _RUN_END.set(end)
    try:
        for i, (name, make) in enumerate(jobs):
            path = make(out / f"{name}.png")
            if path is not None:
                paths[name] = path
            if progress is not None:
                progress(i + 1, len(jobs))
    finally:
        _RUN_END.reset(token)
    return paths


__all__ = ["skeleton", "write_figures", "JOINT_NAMES"]
