"""`humanoid-gait study-report RESULTS`: the pictures and a Markdown summary of a sweep's or a tune's
results directory (or its Parquet table).

    heatmap_sustainable.png   share of sustainable trials over two swept parameters (--x, --y; default
                              the study's first two), each cell the mean over the other parameters/repeats
    heatmap_feasible.png      the mean contact feasible fraction over the same cells
    pareto.png                cost of transport against tracking RMS of the sustainable trials, the
                              non-dominated ones (lower is better in both) joined
    history.png               (tune) each trial's value and the best feasible value so far
    summary.md                counts by status, the figures, the best trials
"""
from __future__ import annotations

import argparse
import json
import math
import sys
from collections import Counter
from pathlib import Path

import numpy as np


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="humanoid-gait study-report", description=__doc__.split("\n\n")[0])
    p.add_argument("results", help="a results directory of sweep/tune, or its .parquet table")
    p.add_argument("--out", default=None, help="where the figures and summary.md go (default RESULTS/report)")
    p.add_argument("--x", default=None, help="parameter of the heat maps' x axis (default the first swept)")
    p.add_argument("--y", default=None, help="parameter of the heat maps' y axis (default the second swept)")
    p.add_argument("--title", default=None, help="title prefix of the figures (default the study name)")
    return p


def _num(v):
    return None if v is None or (isinstance(v, float) and math.isnan(v)) else v


def load_rows(path: Path) -> tuple[list[dict], dict]:
    from .spec import StudyError
    from .store import read_table
    if path.is_dir():
        meta = json.loads((path / "study.json").read_text()) if (path / "study.json").exists() else {}
        for name in ("trials.parquet", "results.parquet"):
            if (path / name).exists():
                return read_table(path / name), meta
        raise StudyError(f"{path}: no results.parquet or trials.parquet (run sweep or tune into it first)")
    if not path.exists():
        raise StudyError(f"{path} does not exist")
    meta_path = path.parent / "study.json"
    return read_table(path), (json.loads(meta_path.read_text()) if meta_path.exists() else {})


def param_names(rows: list[dict]) -> list[str]:
    names = []
    for r in rows:
        names += [k[len("param."):] for k in r if k.startswith("param.") and k[len("param."):] not in names]
    return names


MAX_CELLS = 8           # a parameter with more distinct values (random, LHS, tune) is binned


def _axis(rows, name: str):
    """(cell labels, cell of a row): the distinct values, or MAX_CELLS - 2 equal bins of a sampled one."""
    values = sorted({r[f"param.{name}"] for r in rows if r.get(f"param.{name}") is not None}, key=_sort_key)
    numeric = all(isinstance(v, (int, float)) for v in values)
    if len(values) <= MAX_CELLS or not numeric:
        index = {v: i for i, v in enumerate(values)}
        return values, lambda r: index.get(r.get(f"param.{name}"))
    n = MAX_CELLS - 2
    edges = np.linspace(float(values[0]), float(values[-1]), n + 1)
    centres = [float(v) for v in 0.5 * (edges[:-1] + edges[1:])]

    def cell(r):
        v = r.get(f"param.{name}")
        return None if v is None else int(min(np.searchsorted(edges, float(v), side="right") - 1, n - 1))
    return centres, cell


def cell_grid(rows, x: str, y: str, metric) -> tuple[list, list, np.ndarray]:
    xs, xcell = _axis(rows, x)
    ys, ycell = _axis(rows, y)
    sums = {}
    for r in rows:
        i, j, v = xcell(r), ycell(r), metric(r)
        if i is None or j is None or v is None:
            continue
        sums.setdefault((j, i), []).append(float(v))
    grid = np.full((len(ys), len(xs)), np.nan)
    for (j, i), vals in sums.items():
        grid[j, i] = float(np.mean(vals))
    return xs, ys, grid


def _sort_key(v):
    return (0, float(v), "") if isinstance(v, (int, float)) else (1, 0.0, str(v))


def heatmap(path: Path, rows, x, y, metric, label: str, title: str) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    xs, ys, grid = cell_grid(rows, x, y, metric)
    fig, ax = plt.subplots(figsize=(1.1 * len(xs) + 2.5, 0.7 * len(ys) + 2.0))
    im = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=0.0, vmax=1.0, aspect="auto")
    ax.set_xticks(range(len(xs)), [f"{v:g}" if isinstance(v, (int, float)) else str(v) for v in xs])
    ax.set_yticks(range(len(ys)), [f"{v:g}" if isinstance(v, (int, float)) else str(v) for v in ys])
    ax.set_xlabel(x)
    ax.set_ylabel(y)
    for j in range(len(ys)):
        for i in range(len(xs)):
            if np.isfinite(grid[j, i]):
                ax.text(i, j, f"{grid[j, i]:.2f}", ha="center", va="center", fontsize=8)
    fig.colorbar(im, ax=ax, label=label)
    ax.set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def pareto_indices(points: np.ndarray) -> list[int]:
    """Indices of the non-dominated points (minimising both columns), sorted by the first."""
    keep = []
    for i, p in enumerate(points):
        dominated = np.any(np.all(points <= p, axis=1) & np.any(points < p, axis=1))
        if not dominated:
            keep.append(i)
    return sorted(keep, key=lambda i: points[i, 0])


def pareto_plot(path: Path, rows, title: str, highlight: dict | None = None) -> Path | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [r for r in rows if r.get("sustainable") and _num(r.get("cost_of_transport")) is not None
          and _num(r.get("tracking_rms_m")) is not None]
    if not ok:
        return None
    pts = np.array([[r["tracking_rms_m"] * 1e3, r["cost_of_transport"]] for r in ok])
    front = pareto_indices(pts)
    fig, ax = plt.subplots(figsize=(5.5, 4.0))
    ax.scatter(pts[:, 0], pts[:, 1], s=14, color="0.6", label="sustainable trials")
    ax.plot(pts[front, 0], pts[front, 1], "o-", color="C3", ms=5, label="Pareto front")
    for name, row in (highlight or {}).items():
        if row is not None and _num(row.get("cost_of_transport")) is not None:
            ax.plot(row["tracking_rms_m"] * 1e3, row["cost_of_transport"], "*", ms=14, label=name)
    return _save(fig, ax, path, "tracking RMS [mm]", "cost of transport W+/(m g d)", title)


def history_plot(path: Path, rows, title: str, minimise: bool = True) -> Path | None:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    told = [r for r in rows if "optuna_state" in r and r.get("optuna_state")]
    if not told:
        return None
    told.sort(key=lambda r: r["trial"])
    fig, ax = plt.subplots(figsize=(6.0, 3.8))
    feas = [(r["trial"], r["optuna_value"]) for r in told if r.get("feasible") and _num(r.get("optuna_value")) is not None]
    pruned = [r["trial"] for r in told if r["optuna_state"] == "PRUNED"]
    bad = [r["trial"] for r in told if not r.get("feasible") and r["optuna_state"] != "PRUNED"]
    if feas:
        t, v = np.array(feas).T
        ax.plot(t, v, "o", ms=4, color="C0", label="feasible trial")
        ax.plot(t, np.minimum.accumulate(v) if minimise else np.maximum.accumulate(v), "-", color="C3",
                label="best so far")
    lo = ax.get_ylim()[0] if feas else 0.0
    if pruned:
        ax.plot(pruned, [lo] * len(pruned), "v", color="C1", ms=5, label="pruned")
    if bad:
        ax.plot(bad, [lo] * len(bad), "x", color="0.4", ms=5, label="fell / infeasible")
    return _save(fig, ax, path, "trial", "objective", title)


def _save(fig, ax, path: Path, xlabel: str, ylabel: str, title: str) -> Path:
    import matplotlib.pyplot as plt
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def summary_markdown(rows, meta, figures: dict, x, y) -> str:
    name = meta.get("name", "study")
    counts = Counter(r.get("status") for r in rows)
    lines = [f"# {name}", "", f"{len(rows)} trials ({meta.get('kind', 'sweep')}, code {rows[0].get('code_version') if rows else '?'}): "
             + ", ".join(f"{k} {v}" for k, v in sorted(counts.items(), key=lambda kv: str(kv[0]))) + ".",
             f"Sustainable: {sum(bool(r.get('sustainable')) for r in rows)} of {len(rows)}.", ""]
    for label, fig in figures.items():
        if fig is not None:
            lines += [f"![{label}]({fig.name})", ""]
    ok = [r for r in rows if r.get("sustainable") and _num(r.get("cost_of_transport")) is not None]
    if ok:
        names = param_names(rows)
        lines += ["Lowest cost of transport among the sustainable trials:", "",
                  "| trial | " + " | ".join(names) + " | CoT | tracking RMS mm | feasible contact |",
                  "|---" * (len(names) + 4) + "|"]
        for r in sorted(ok, key=lambda r: r["cost_of_transport"])[:5]:
            vals = [f"{r.get('param.' + n):.4g}" if isinstance(r.get("param." + n), float) else str(r.get("param." + n))
                    for n in names]
            rms = _num(r.get("tracking_rms_m"))
            feas = _num(r.get("contact_feasible_fraction"))
            lines.append(f"| {r['trial']} | " + " | ".join(vals) + f" | {r['cost_of_transport']:.4f} | "
                         + (f"{rms * 1e3:.2f}" if rms is not None else "-") + " | "
                         + (f"{feas:.1%}" if feas is not None else "-") + " |")
        lines.append("")
    failed = [r for r in rows if r.get("status") not in ("ok", "pruned")]
    if failed:
        reasons = Counter((r.get("reason") or "").split(":")[-1].strip()[:60] for r in failed)
        lines += ["Why runs ended early (most common):", ""] + [f"- {n}× {k}" for k, n in reasons.most_common(5)] + [""]
    return "\n".join(lines)


def make_report(results, out=None, x=None, y=None, title=None) -> dict:
    results = Path(results)
    rows, meta = load_rows(results)
    base = results if results.is_dir() else results.parent
    out = Path(out) if out else base / "report"
    out.mkdir(parents=True, exist_ok=True)
    names = param_names(rows)
    x = x or (names[0] if names else None)
    y = y or (names[1] if len(names) > 1 else None)
    title = title or meta.get("name", "study")
    figures: dict = {}
    if x and y:
        figures["sustainable"] = heatmap(out / "heatmap_sustainable.png", rows, x, y,
                                         lambda r: 1.0 if r.get("sustainable") else 0.0,
                                         "sustainable share", f"{title}: sustainable")
        figures["feasible"] = heatmap(out / "heatmap_feasible.png", rows, x, y,
                                      lambda r: _num(r.get("contact_feasible_fraction")) if r.get("status") != "error"
                                      else None, "contact feasible fraction", f"{title}: contact feasible")
    figures["pareto"] = pareto_plot(out / "pareto.png", rows, f"{title}: cost of transport vs tracking")
    direction = ((meta.get("study") or {}).get("tune") or {}).get("direction", "minimize")
    figures["history"] = history_plot(out / "history.png", rows, f"{title}: optimisation history",
                                      minimise=direction != "maximize")
    md = out / "summary.md"
    md.write_text(summary_markdown(rows, meta, figures, x, y))
    return {"summary": md, **{k: v for k, v in figures.items() if v is not None}}


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from ..config import ConfigError
    try:
        made = make_report(args.results, args.out, args.x, args.y, args.title)
    except (ConfigError, ValueError, OSError) as exc:
        print(f"humanoid-gait study-report: {exc}", file=sys.stderr)
        return 2
    for k, v in made.items():
        print(f"{k}: {v}")
    return 0
