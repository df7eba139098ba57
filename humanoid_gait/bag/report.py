"""`humanoid-gait analyze` and `humanoid-gait compare`: figures, metrics and comparisons of recorded
runs, from the bags alone (no rclpy; humanoid_gait.bag.rows reads the arrays and the config).

    humanoid-gait analyze BAG [--out DIR] [--no-gif]
        DIR (default: BAG without .mcap + "-analysis"): metrics.json, metrics.csv (metric,value),
        ticks.csv (every per-tick signal), fig5_01 ... fig5_18 and fig_contact.png
        (humanoid_gait.analysis.figures), gait.gif unless --no-gif (humanoid_gait.analysis.animation)
    humanoid-gait compare BAG_A BAG_B [--out DIR]
        a side-by-side table of the main metrics (printed; compare.md, compare.json) and overlaid
        plots: compare_tracking.png (O1, G1 actual and reference), compare_torques.png,
        compare_ground_forces.png

A damaged bag (truncated, a corrupt chunk) is analysed as far as it is readable, with one line on
stderr saying how much was read (exit 0, the metrics' `bag_read` says it too); a file that is no bag
or holds nothing readable (empty, text, not MCAP, cut inside its first record), and an MCAP of another
program (not ROS 2 CDR messages, or none of a humanoid_gait run's topics) is one line on stderr and
exit code 2; a run too short to analyse exits 1. A failed run's bag (a numerical failure, an abort, a
recorder killed mid-way) is analysed as far as it goes: its figures mark the last tick and why it
failed (the run's reports in the bag, else its summary JSON beside it), metrics.json has `failure`.
"""
from __future__ import annotations

import csv
import json
import sys
import warnings
from pathlib import Path

import numpy as np

from ..analysis.human_gait import comparison_text, walker_figures
from ..dynamics.contact import summarize_contacts
from ..model.phases import PHASES
from ..options import OneLineParser, whole_number
from ..runner.metrics import contact_lines, metrics_by_law
from .reader import BagError
from .rows import BagConfigWarning, BagRun, read_run


def _progress(label: str, quiet: bool):
    if quiet:
        return None
    from humanoid_gait.analysis.progress import ProgressLine
    return ProgressLine(label)


def load(path: str | Path, quiet: bool = False) -> BagRun:
    """The bag's run (humanoid_gait.bag.rows.read_run). A damaged bag is used as far as it is readable:
    one line on stderr says how much was read ("warning: BAG: read 966 of ? messages (t = 0.00-0.62 s):
    the file ends early ..."); BagError if it is no bag or nothing in it is readable."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always", BagConfigWarning)
        run = read_run(path, progress=_progress(f"read {Path(path).name}", quiet))
    if run.damage:
        print(f"warning: {path}: {run.damage}; using the {run.n_ticks} ticks read", file=sys.stderr)
    if run.end_mark is not None and run.reported_failure:      # a damaged bag's end: said just above
        t_end, tick, why = run.end_mark
        print(f"note: {path}: the run failed after tick {tick} (t = {t_end:.2f} s, the last one recorded whole): "
              f"{' '.join(why.split())}",
              file=sys.stderr)
    for w in caught:
        print(f"warning: {w.message}", file=sys.stderr)
    return run


def run_metrics(run: BagRun) -> dict:
    from humanoid_gait.analysis.metrics import compute_metrics
    p = run.model.params
    metrics = compute_metrics(run.rows, p.total_mass, p.gravity, last_run_complete=run.last_run_complete)
    if "contact" in run.rows:
        metrics["contact"] = summarize_contacts(run.rows["phase"], run.rows["contact"], p.weight, PHASES)
    metrics["human_gait"] = walker_figures(run.rows, p.total_mass, p.gravity, p.height, metrics)
    if "law" in run.rows:          # split by the control law active at each tick (runner/switching.py)
        metrics["by_law"] = metrics_by_law(run.rows, run.laws)
    metrics.update(bag=str(run.path), controller=run.controller, stop_reason=run.stop_reason,
                   config_from_bag=run.config_from_bag, walker_height_m=float(p.height),
                   bag_complete=not run.damage, bag_read=run.damage or None, notes=list(run.notes))
    end = run.end_mark
    metrics["failure"] = None if end is None else {"last_t_s": end[0], "last_tick": end[1], "reason": end[2]}
    return metrics


def flat_items(tree, prefix: str = ""):
    """(dotted key, scalar) of a nested metrics dict; lists are indexed."""
    if isinstance(tree, dict):
        for key, value in tree.items():
            yield from flat_items(value, f"{prefix}{key}.")
    elif isinstance(tree, (list, tuple)):
        for i, value in enumerate(tree):
            yield from flat_items(value, f"{prefix}{i}.")
    else:
        yield prefix[:-1], tree


def write_metrics_csv(metrics: dict, path: Path) -> Path:
    from humanoid_gait.analysis.metrics import jsonable
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["metric", "value"])
        for key, value in flat_items(jsonable(metrics)):
            w.writerow([key, "" if value is None else value])
    return path


def analyze(bag: str | Path, out: str | Path | None = None, gif: bool = False, quiet: bool = False,
            fps: int = 20, ticks_per_frame: int = 5) -> dict:
    """Every output of one bag; returns {name: path} (and 'metrics': the dict)."""
    from humanoid_gait.analysis.figures import write_figures
    from humanoid_gait.analysis.metrics import write_metrics_json, write_ticks_csv
    bag = Path(bag)
    out = Path(out) if out else bag.with_name(bag.name.removesuffix(".mcap") + "-analysis")
    out.mkdir(parents=True, exist_ok=True)
    run = load(bag, quiet)
    if run.n_ticks < 2:
        raise ValueError(f"{bag}: {run.n_ticks} ticks, too few to analyse")
    metrics = run_metrics(run)
    paths: dict = {"metrics": metrics}
    paths["metrics.json"] = write_metrics_json(metrics, out / "metrics.json")
    paths["metrics.csv"] = write_metrics_csv(metrics, out / "metrics.csv")
    paths["ticks.csv"] = write_ticks_csv(run.rows, out / "ticks.csv", run.reaction_labels or None)
    paths.update(write_figures(run.rows, run.model, out, progress=_progress("figures", quiet), end=run.end_mark))
    if gif:
        from humanoid_gait.analysis.animation import write_gif
        paths["gait.gif"] = write_gif(run.rows, run.model, out / "gait.gif", fps=fps,
                                      ticks_per_frame=ticks_per_frame, progress=_progress("gif", quiet))
    return paths


# --- compare --------------------------------------------------------------------------------------------
def _get(tree: dict, dotted: str):
    for part in dotted.split("."):
        if not isinstance(tree, dict) or part not in tree:
            return None
        tree = tree[part]
    return tree


TRACKED = ("O1.x", "O1.y", "O1.z", "G1.x", "G1.y", "G1.z", "heel.x", "heel.y", "heel.z")


def table_rows(metrics: dict, laws: list[str] = ()) -> list[tuple[str, str, object]]:
    """(metric, unit, value) of the comparison table; with `laws`, the by-law rows of each."""
    rows = [
        ("ticks", "", metrics.get("ticks")),
        ("duration", "s", metrics.get("duration_s")),
        ("distance (O1 x)", "m", metrics.get("distance_m")),
        ("speed", "m/s", metrics.get("speed_m_s")),
        ("heel strikes", "", _get(metrics, "steps.heel_strikes")),
        ("step length", "m", _get(metrics, "steps.step_length_m")),
        ("cadence", "steps/min", _get(metrics, "steps.cadence_steps_per_min")),
        ("mechanical work sum|T qd|", "J", _get(metrics, "work.mechanical_work_J")),
        ("positive work", "J", _get(metrics, "work.positive_work_J")),
        ("cost of transport", "", _get(metrics, "work.cost_of_transport")),
    ]
    tracking = _get(metrics, "tracking_m.all") or {}
    for label in TRACKED:
        rms = (tracking.get(label) or {}).get("rms")
        rows.append((f"tracking RMS {label}", "mm", None if rms is None else 1e3 * rms))
    torques = metrics.get("torque_Nm") or {}
    if torques:
        peak = max(torques.items(), key=lambda kv: kv[1]["peak"])
        rows.append(("peak |torque|", "N m", peak[1]["peak"]))
        rows.append(("  at joint", "", peak[0]))
        rows.append(("RMS torque (mean over joints)", "N m", float(np.mean([v["rms"] for v in torques.values()]))))
    rows.append(("peak Fz left", "N", _get(metrics, "ground_peak_fz_N.left")))
    rows.append(("peak Fz right", "N", _get(metrics, "ground_peak_fz_N.right")))
    rows.append(("loop-closure error max", "m", _get(metrics, "loop_closure_error_m.max")))
    for law in laws:
        part = (metrics.get("by_law") or {}).get(law) or {}
        rows.append((f"[{law}] ticks", "", part.get("ticks")))
        rows.append((f"[{law}] distance", "m", part.get("distance_m")))
        rows.append((f"[{law}] speed", "m/s", part.get("speed_m_s")))
        for label in ("O1.z", "heel.z"):
            rms = (part.get("tracking_rms_m") or {}).get(label)
            rows.append((f"[{law}] tracking RMS {label}", "mm", None if rms is None else 1e3 * rms))
        peak = part.get("peak_torque_Nm") or {}
        rows.append((f"[{law}] peak |torque|", "N m", max(peak.values()) if peak else None))
    failure = metrics.get("failure") or {}
    rows.append(("failed after", "s", failure.get("last_t_s")))
    rows.append(("  why", "", (failure.get("reason") or "")[:60] or None))
    return rows


def _fmt(value) -> str:
    if value is None:
        return "-"
    if isinstance(value, str):
        return value
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    value = float(value)
    if value != 0 and (abs(value) < 1e-3 or abs(value) >= 1e5):
        return f"{value:.3e}"
    return f"{value:.4g}"


def comparison_table(names: list[str], metrics: list[dict]) -> tuple[list[str], list[list[str]]]:
    header = ["metric", "unit"] + names
    laws = list(dict.fromkeys(law for m in metrics for law in (m.get("by_law") or {})))
    if len(laws) < 2 and all(len(m.get("by_law") or {}) < 2 for m in metrics):
        laws = []                  # no run switched its law: the whole-run rows say it all
    per = [table_rows(m, laws) for m in metrics]
    body = []
    for i, (label, unit, _) in enumerate(per[0]):
        body.append([label, unit] + [_fmt(p[i][2]) for p in per])
    return header, body


def render_text(header, body) -> str:
    widths = [max(len(str(r[i])) for r in [header] + body) for i in range(len(header))]
    line = lambda r: "  ".join(str(c).ljust(w) if i < 2 else str(c).rjust(w) for i, (c, w) in enumerate(zip(r, widths)))
    return "\n".join([line(header), "  ".join("-" * w for w in widths)] + [line(r) for r in body])


def render_markdown(header, body) -> str:
    cell = lambda c: str(c).replace("|", "\\|")         # a label's own | would open a new column
    out = ["| " + " | ".join(map(cell, header)) + " |",
           "|" + "|".join(["---", "---"] + ["---:"] * (len(header) - 2)) + "|"]
    out += ["| " + " | ".join(map(cell, r)) + " |" for r in body]
    return "\n".join(out) + "\n"


def compare_figures(runs: list[BagRun], out: Path) -> dict:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from humanoid_gait.analysis.figures import reference_at_target
    from humanoid_gait.model.names import JOINT_NAMES, KEY_POINTS
    colours = ("tab:blue", "tab:red", "tab:green", "tab:purple")
    paths = {}

    def mark_ends(fig) -> None:
        """Each failed run's last recorded tick, a dotted line in its colour, and why, below."""
        notes = []
        for run, colour in zip(runs, colours):
            if run.end_mark is not None:
                t_end, tick, why = run.end_mark
                for ax in fig.axes:
                    ax.axvline(t_end, color=colour, lw=1.0, ls=":", zorder=5)
                notes.append(f"{run.label} failed after tick {tick} (t = {t_end:.2f} s): {' '.join(why.split())}"[:120])
        for i, note in enumerate(notes):
            fig.text(0.01, 0.003 + 0.02 * i, note, fontsize=7, color="0.2", ha="left", va="bottom")

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for r, point in enumerate(("O1", "G1")):
        index = KEY_POINTS.index(point)
        for a, axis in enumerate("xyz"):
            ax = axes[r, a]
            for run, colour in zip(runs, colours):
                rows = run.rows
                ax.plot(rows["t"], rows["points"][:, index, a], color=colour, lw=1.3, label=f"{run.label} actual")
                if "ref_p" in rows:
                    j = ("O1", "heel", "G1").index(point) * 3 + a
                    t_ref, ref = reference_at_target(rows, j)
                    ax.plot(t_ref, ref, color=colour, lw=1.0, ls="--", label=f"{run.label} reference")
            ax.set_title(f"{point}.{axis}")
            ax.set_ylabel("m")
            ax.grid(alpha=0.3)
            if r == 1:
                ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Tracking: actual (solid) and reference at t + Δt (dashed)")
    fig.tight_layout()
    mark_ends(fig)
    paths["compare_tracking"] = out / "compare_tracking.png"
    fig.savefig(paths["compare_tracking"], dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(3, 4, figsize=(15, 8), sharex=True)
    for j, name in enumerate(JOINT_NAMES):
        ax = axes.flat[j]
        for run, colour in zip(runs, colours):
            if "torques" in run.rows:
                ax.plot(run.rows["t"], run.rows["torques"][:, j], color=colour, lw=1.0, label=run.label)
        ax.set_title(name, fontsize=9)
        ax.grid(alpha=0.3)
    for ax in axes[-1]:
        ax.set_xlabel("t [s]")
    for ax in axes[:, 0]:
        ax.set_ylabel("N m")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("Joint torques")
    fig.tight_layout()
    mark_ends(fig)
    paths["compare_torques"] = out / "compare_torques.png"
    fig.savefig(paths["compare_torques"], dpi=100)
    plt.close(fig)

    fig, axes = plt.subplots(2, 3, figsize=(13, 6.5), sharex=True)
    for s, side in enumerate(("left", "right")):
        for c, comp in enumerate(("Fx", "Fy", "Fz")):
            ax = axes[s, c]
            for run, colour in zip(runs, colours):
                if "ground" in run.rows:
                    g = run.rows["ground"]
                    value = np.where(g[:, s, 9] > 0, g[:, s, c], np.nan)
                    ax.plot(run.rows["t"], value, color=colour, lw=1.0, label=run.label)
            ax.set_title(f"{side} foot {comp}")
            ax.set_ylabel("N")
            ax.grid(alpha=0.3)
            if s == 1:
                ax.set_xlabel("t [s]")
    axes[0, 0].legend(fontsize=7)
    fig.suptitle("Ground reaction forces (feet in contact)")
    fig.tight_layout()
    mark_ends(fig)
    paths["compare_ground_forces"] = out / "compare_ground_forces.png"
    fig.savefig(paths["compare_ground_forces"], dpi=100)
    plt.close(fig)
    return paths


def compare(bag_a: str | Path, bag_b: str | Path, out: str | Path | None = None, quiet: bool = False) -> dict:
    from humanoid_gait.analysis.metrics import jsonable
    runs = [load(bag_a, quiet), load(bag_b, quiet)]
    out = Path(out) if out else Path(bag_a).with_name("compare-" + "-vs-".join(r.path.stem for r in runs))
    out.mkdir(parents=True, exist_ok=True)
    metrics = [run_metrics(r) for r in runs]
    names = [r.label for r in runs]
    if names[0] == names[1]:
        names = [f"A: {names[0]}", f"B: {names[1]}"]
    header, body = comparison_table(names, metrics)
    text = render_text(header, body)
    paths: dict = {"text": text, "metrics": metrics}
    paths["compare.md"] = out / "compare.md"
    paths["compare.md"].write_text(f"# {names[0]} vs {names[1]}\n\n" + render_markdown(header, body))
    paths["compare.json"] = out / "compare.json"
    paths["compare.json"].write_text(json.dumps(jsonable({
        "bags": [str(r.path) for r in runs], "names": names, "header": header, "table": body,
        "metrics": metrics}), indent=2) + "\n")
    paths.update(compare_figures(runs, out))
    return paths


# --- command lines -----------------------------------------------------------------------------------
def one_line(error: BaseException) -> str:
    return " ".join(str(error).split()) or type(error).__name__


def analyze_main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="humanoid-gait analyze", description="Figures and metrics of a recorded run (from the bag alone)")
    p.add_argument("bag", help="the run's .mcap")
    p.add_argument("--out", default=None, help="output directory (default: <bag>-analysis next to the bag)")
    p.add_argument("--gif", dest="gif", action="store_true", default=True,
                   help="write the gait.gif animation (the default)")
    p.add_argument("--no-gif", dest="gif", action="store_false", help="skip the animation")
    p.add_argument("--fps", type=whole_number(1), default=20, help="frames per second of gait.gif (default 20)")
    p.add_argument("--ticks-per-frame", type=whole_number(1), default=5,
                   help="ticks drawn per frame of gait.gif: 5 ticks of 10 ms at 20 fps is real time (default 5)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    a = p.parse_args(argv)
    try:
        paths = analyze(a.bag, a.out, gif=a.gif, quiet=a.quiet, fps=a.fps, ticks_per_frame=a.ticks_per_frame)
    except BagError as error:              # no bag, or nothing readable in it: one plain line
        print(f"analyze: {one_line(error)}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as error:
        print(f"analyze: {one_line(error)}", file=sys.stderr)
        return 1
    m = paths.pop("metrics")
    for name, path in paths.items():
        print(path)
    work = (m.get("work") or {}).get("mechanical_work_J")
    print(f"{m['ticks']} ticks, {m['distance_m']:.3f} m at {m['speed_m_s'] or 0:.3f} m/s, controller "
          f"{m.get('controller') or '?'}" + (f", mechanical work {work:.1f} J" if work is not None else ""))
    if m.get("contact"):
        print("contact: " + contact_lines(m["contact"]))
    print(comparison_text(m["human_gait"]))
    return 0


def compare_main(argv: list[str] | None = None) -> int:
    p = OneLineParser(prog="humanoid-gait compare", description="Compare two recorded runs")
    p.add_argument("bag_a", metavar="BAG_A", help="the first run's .mcap (the reference)")
    p.add_argument("bag_b", metavar="BAG_B", help="the second run's .mcap, compared with BAG_A")
    p.add_argument("--out", default=None, help="output directory (default: compare-<a>-vs-<b> next to BAG_A)")
    p.add_argument("--quiet", action="store_true", help="no progress bars")
    a = p.parse_args(argv)
    try:
        paths = compare(a.bag_a, a.bag_b, a.out, quiet=a.quiet)
    except BagError as error:              # no bag, or nothing readable in it: one plain line
        print(f"compare: {one_line(error)}", file=sys.stderr)
        return 2
    except (OSError, ValueError) as error:
        print(f"compare: {one_line(error)}", file=sys.stderr)
        return 1
    print(paths.pop("text"))
    paths.pop("metrics")
    for path in paths.values():
        print(path)
    return 0
