"""The README's study figures, from real runs of the shipped study files (config/studies/):

    python scripts/study_figures.py [--out docs/img/studies] [--work out/study-figures] [--quick]

1. the body-size envelope of each shipped control law (body_envelope_*.yaml, 40-100 kg x 1.40-2.00 m):
   envelope.png, the share of sustainable trials and the contact feasible fraction per cell;
2. the OPC weight tuning for cost of transport (tune_opc_cot.yaml, --tune-trials trials): history.png
   and before_after.png, the default weights against the best ones over the study's gait cycles.
--quick: a 4 x 4 envelope of 2-cycle trials and 8 tuning trials of 4 cycles (about a minute on 2 cores).
Results directories stay in --work (a run again resumes them).
"""
from __future__ import annotations

import argparse
import shutil
import sys
from pathlib import Path

import yaml

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))

from humanoid_gait.config import read_yaml_file  # noqa: E402
from humanoid_gait.study import report, sweep, tune  # noqa: E402

LAWS = ("opc", "resolved_acceleration")


def _study_file(name: str, work: Path, quick: bool, edit) -> Path:
    body = read_yaml_file(REPO / "config" / "studies" / name, "study file")
    if quick:
        edit(body)
    path = work / name
    path.write_text(yaml.safe_dump(body, sort_keys=False))
    return path


def envelope(work: Path, out: Path, quick: bool, engine_args: list[str]) -> Path:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    def coarse(body):
        body["parameters"]["walker.mass"]["num"] = 4
        body["parameters"]["walker.height"]["num"] = 4
        body["run"] = {"cycles": 2}
    fig, axes = plt.subplots(2, len(LAWS), figsize=(5.2 * len(LAWS), 8.0), squeeze=False)
    for col, law in enumerate(LAWS):
        path = _study_file(f"body_envelope_{law}.yaml", work, quick, coarse)
        res = work / f"envelope-{law}"
        if sweep.main([str(path), "--out", str(res), *engine_args]) != 0:
            raise SystemExit(f"the {law} envelope sweep did not finish")
        rows, _ = report.load_rows(res)
        cycles = rows[0].get("cycles_wanted")
        for row_i, (label, metric) in enumerate((
                (f"sustainable ({cycles} gait cycles)", lambda r: 1.0 if r.get("sustainable") else 0.0),
                ("contact feasible fraction", lambda r: r.get("contact_feasible_fraction")))):
            xs, ys, grid = report.cell_grid(rows, "walker.mass", "walker.height", metric)
            ax = axes[row_i, col]
            lo = 0.0 if row_i == 0 else 0.8
            im = ax.imshow(grid, origin="lower", cmap="RdYlGn", vmin=lo, vmax=1.0, aspect="auto")
            ax.set_xticks(range(len(xs)), [f"{v:g}" for v in xs])
            ax.set_yticks(range(len(ys)), [f"{v:.2f}" for v in ys])
            ax.set_xlabel("body mass m [kg]")
            ax.set_ylabel("body height h [m]")
            for j in range(len(ys)):
                for i in range(len(xs)):
                    if grid[j, i] == grid[j, i]:
                        ax.text(i, j, f"{grid[j, i]:.2f}", ha="center", va="center", fontsize=7)
            ax.set_title(f"{law}: {label}", fontsize=9)
            fig.colorbar(im, ax=ax, fraction=0.046)
    fig.suptitle("Body-size envelope (humanoid-gait sweep config/studies/body_envelope_*.yaml)", fontsize=10)
    fig.tight_layout()
    target = out / "envelope.png"
    fig.savefig(target, dpi=100)
    plt.close(fig)
    return target


def tuning(work: Path, out: Path, quick: bool, trials: int, engine_args: list[str]) -> list[Path]:
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation
    from humanoid_gait.study.trial import run_metrics

    def short(body):
        body["run"] = {"cycles": 4}
        body["tune"]["constraints"][0]["min"] = 4
    path = _study_file("tune_opc_cot.yaml", work, quick, short)
    res = work / "tune-opc-cot"
    if tune.main([str(path), "--out", str(res), "--trials", str(trials), *engine_args]) != 0:
        raise SystemExit("the tuning study found no feasible trial")
    made = report.make_report(res, out=work / "tune-report")
    shutil.copy(made["history"], out / "tune_history.png")
    cycles = int(read_yaml_file(path, "study file")["run"]["cycles"])
    runs = {}
    for label, cfg in (("default weights", load_config(None, {"simulation.controller": "opc"})),
                       ("tuned weights", load_config(res / "best.yaml"))):
        sim = Simulation(cfg)
        p = sim.stages.model.params
        rec = sim.run(cycles=cycles)
        runs[label] = (rec, run_metrics(rec.rows, p.weight, p.total_mass, p.gravity))
    figs = [("cost_of_transport", "cost of transport", 1.0), ("tracking_rms_m", "tracking RMS [mm]", 1e3),
            ("positive_work_J", "positive work [J]", 1.0), ("peak_torque_max_Nm", "peak |torque| [N m]", 1.0),
            ("contact_feasible_fraction", "contact feasible fraction", 1.0)]
    fig, axes = plt.subplots(1, len(figs), figsize=(2.3 * len(figs), 3.2))
    for ax, (key, label, k) in zip(axes, figs):
        vals = [runs[n][1][key] * k for n in runs]
        ax.bar(range(len(vals)), vals, color=["0.6", "C2"])
        ax.set_xticks(range(len(vals)), ["default", "tuned"])
        ax.set_title(label, fontsize=9)
        for i, v in enumerate(vals):
            ax.text(i, v, f"{v:.3g}", ha="center", va="bottom", fontsize=8)
    fig.suptitle(f"OPC weights tuned for cost of transport ({cycles} gait cycles, tracking RMS <= 10 mm)",
                 fontsize=10)
    fig.tight_layout()
    target = out / "tune_before_after.png"
    fig.savefig(target, dpi=100)
    plt.close(fig)
    for name, (rec, m) in runs.items():
        print(f"{name}: {rec.status} {rec.cycles} cycles, CoT {m['cost_of_transport']:.4f}, "
              f"tracking RMS {1e3 * m['tracking_rms_m']:.2f} mm, feasible {m['contact_feasible_fraction']:.1%}")
    shutil.copy(res / "best.yaml", out / "tune_opc_cot_best.yaml")
    return [out / "tune_history.png", target]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=str(REPO / "docs" / "img" / "studies"))
    ap.add_argument("--work", default=str(REPO / "out" / "study-figures"))
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--tune-trials", type=int, default=None, help="default 24 (quick 8)")
    ap.add_argument("--engine", default="local")
    ap.add_argument("--workers", default=None)
    a = ap.parse_args(argv)
    out, work = Path(a.out), Path(a.work)
    out.mkdir(parents=True, exist_ok=True)
    work.mkdir(parents=True, exist_ok=True)
    engine_args = ["--engine", a.engine] + (["--workers", a.workers] if a.workers else [])
    made = [envelope(work, out, a.quick, engine_args)]
    made += tuning(work, out, a.quick, a.tune_trials or (8 if a.quick else 24), engine_args)
    for p in made:
        print(p)
    return 0


if __name__ == "__main__":
    sys.exit(main())
