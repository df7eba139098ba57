"""Run the walker in-process and write metrics, per-tick CSV, figures and (optionally) a GIF.

    python -m humanoid_gait.analysis --cycles 2 --controller opc --out /tmp/figs [--gif]
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..config import ALLOW_UNTESTED, ConfigError, check_tested_body, parse_override
from ..control.parameters import load_run_config
from ..control.registry import load_controller
from ..errors import GaitError
from ..options import OneLineParser, whole_number
from ..sim import Simulation, build_model
from .metrics import compute_metrics, write_metrics_json, write_ticks_csv
from .progress import ProgressLine


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m humanoid_gait.analysis", description=__doc__,
                       formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--cycles", type=whole_number(1), default=2, help="gait cycles to simulate (default 2)")
    ap.add_argument(ALLOW_UNTESTED, action="store_true",
                    help="run a body outside the tested range (humanoid_gait.config.TESTED_MASS, TESTED_HEIGHT)")
    ap.add_argument("--controller", default="opc",
                    help="control law: opc (default) | resolved_acceleration | package.module:Class | entry-point name")
    ap.add_argument("--params", help="ROS 2 parameter file overriding config/walker.yaml")
    ap.add_argument("--out", default="figs", help="output directory (default figs/)")
    ap.add_argument("--gif", action="store_true", help="also write gait.gif")
    ap.add_argument("--fps", type=whole_number(1), default=20, help="with --gif: frames per second (default 20)")
    ap.add_argument("--ticks-per-frame", type=whole_number(1), default=5,
                    help="with --gif: ticks drawn per frame: 5 ticks of 10 ms at 20 fps is real time (default 5)")
    ap.add_argument("overrides", nargs="*", help="key:=value overrides (dotted keys)")
    a = ap.parse_args(argv)
    try:                                  # a configuration mistake: one line, exit 2, nothing simulated
        cfg = load_run_config(a.params, dict(parse_override(o) for o in a.overrides), controller=a.controller)
        if not a.allow_untested:
            check_tested_body(cfg)
        model = build_model(cfg)
        controller = load_controller(a.controller, model, cfg)
    except (ConfigError, GaitError, ValueError, OSError) as error:
        print(f"analysis: configuration error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    bar = ProgressLine(f"simulate {controller.name}")
    rec = Simulation(cfg, controller=controller).run(cycles=a.cycles,
                                                    progress=bar.for_simulation())
    bar.close()
    if rec.n_ticks < 2:
        print(f"run {rec.status}: {rec.message}", file=sys.stderr)
        return 1
    out = Path(a.out)
    metrics = compute_metrics(rec.rows, model.params.total_mass, model.params.gravity)
    metrics.update(controller=controller.name, status=rec.status, message=rec.message,
                   cycles=rec.cycles)
    print(write_metrics_json(metrics, out / "metrics.json"))
    print(write_ticks_csv(rec.rows, out / "ticks.csv", rec.reaction_labels))
    from .figures import write_figures
    for p in write_figures(rec.rows, model, out, progress=ProgressLine("figures")).values():
        print(p)
    if a.gif:
        from .animation import write_gif
        print(write_gif(rec.rows, model, out / "gait.gif", fps=a.fps,
                        ticks_per_frame=a.ticks_per_frame, progress=ProgressLine("gif")))
    return 0 if rec.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
