"""The contact and gait figures of the feasible gait (the default) and the thesis preset, for the body
sizes the gait is tested at, Euler and RK4 with substeps: a Markdown table on stdout.

    python scripts/gait_feasibility.py [--cycles 10] [--quick]

Each row is one in-process run (humanoid_gait.sim); the contact figures are runner.metrics's
(dynamics.contact.summarize_contacts), the transition figures are measured at every double-support
entry: the largest joint jump [rad], key-point jump [cm] and the change of kinetic energy [J]. The
`after_start_*` columns leave out the run's first double support (the start from the prescribed
posture, which the contact does not hold yet: docs/contact.md)."""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

from humanoid_gait.config import load_config
from humanoid_gait.dynamics.contact import summarize_contacts
from humanoid_gait.model.phases import PHASES, Phase
from humanoid_gait.runner.metrics import phase_runs
from humanoid_gait.sim import Simulation, summarize

REPO = Path(__file__).resolve().parents[1]
BODIES = ((56.0, 1.60), (45.0, 1.45), (70.0, 1.75), (90.0, 1.90))
INTEGRATORS = (("euler", 1), ("rk4", 2))


def transition_watch(plant) -> list:
    """Wraps plant.set_phase; returns the list it fills with (largest joint jump [rad], largest
    key-point jump [m], change of kinetic energy [J]) at every switch into double support."""
    entries = []
    set_phase = plant.set_phase

    def watched(phase):
        before_q, before_pts, before_e = plant.q.copy(), plant.key_points().copy(), plant.kinetic_energy()
        changed = set_phase(phase)
        if changed and Phase.of(phase).double_support:
            entries.append((float(np.abs(plant.q - before_q).max()),
                            float(np.abs(plant.key_points() - before_pts).max()),
                            plant.kinetic_energy() - before_e))
        return changed
    plant.set_phase = watched
    return entries


def run(preset: Path | None, mass: float, height: float, integrator: str, substeps: int, cycles: int) -> dict:
    cfg = load_config(preset, {"walker.mass": mass, "walker.height": height,
                               "simulation.integrator": integrator, "simulation.substeps": substeps})
    sim = Simulation(cfg)
    entries = transition_watch(sim.stages.plant)
    wall = time.perf_counter()
    rec = sim.run(cycles=cycles)
    wall = time.perf_counter() - wall
    s = summarize(rec)
    c = s["contact"]
    ss = [c["per_phase"][p] for p in ("LSS", "RSS") if p in c["per_phase"]]
    ds = [c["per_phase"][p] for p in ("LDS", "RDS") if p in c["per_phase"]]
    # the same over the run after its first double support (the start from the prescribed posture)
    start_end = phase_runs(rec["phase"])[0][2]
    later = summarize_contacts(rec["phase"][start_end:], rec["contact"][start_end:], sim.stages.model.params.weight,
                               PHASES)["per_phase"].values()
    o1z = rec["points"][:, 0, 2]
    return {"status": rec.status, "cycles": rec.cycles, "phases_ok": _in_order(rec["phase"]),
            "ss_cop_inside": min(p["cop_inside_fraction"] for p in ss), "ds_cop_inside": min(p["cop_inside_fraction"] for p in ds),
            "feasible": c["feasible_fraction"], "min_margin_mm": 1e3 * min(p["min_cop_margin_m"] for p in ss + ds),
            "friction": max(p["max_friction_demand"] for p in ss + ds), "yaw": max(p["max_yaw_demand"] for p in ss + ds),
            "min_normal_bw": min(p["min_normal_force_bw"] for p in ss + ds), "load_step_bw": c["max_load_change_bw_per_tick"],
            "joint_jump": max(e[0] for e in entries), "point_jump_cm": 100 * max(e[1] for e in entries),
            "dKE": max(e[2] for e in entries),
            "after_start_inside": min(p["cop_inside_fraction"] for p in later),
            "after_start_feasible": min(p["feasible_fraction"] for p in later),
            "after_start_margin_mm": 1e3 * min(p["min_cop_margin_m"] for p in later),
            "after_start_friction": max(p["max_friction_demand"] for p in later),
            "after_start_yaw": max(p["max_yaw_demand"] for p in later),
            "o1z_dev_cm": 100 * float(np.abs(o1z - np.median(o1z)).max()), "speed": s.get("speed_m_s", 0.0),
            "rtf": s["duration_s"] / wall if wall else 0.0}


def _in_order(phase) -> bool:
    changes = [int(phase[0])] + [int(b) for a, b in zip(phase[:-1], phase[1:]) if a != b]
    return all((b - a) % 4 == 1 for a, b in zip(changes[:-1], changes[1:]))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=10, help="gait cycles per run (default 10)")
    ap.add_argument("--quick", action="store_true", help="the default body, Euler, both presets only")
    a = ap.parse_args(argv)
    cols = ("status", "cycles", "phases_ok", "ss_cop_inside", "ds_cop_inside", "feasible", "min_margin_mm",
            "friction", "yaw", "after_start_inside", "after_start_feasible", "after_start_margin_mm",
            "after_start_friction", "after_start_yaw", "min_normal_bw", "load_step_bw", "joint_jump",
            "point_jump_cm", "dKE", "o1z_dev_cm", "speed", "rtf")
    print("| gait | body | integrator | " + " | ".join(cols) + " |")
    print("|" + "---|" * (len(cols) + 3))
    for name, preset in (("feasible", None), ("thesis", REPO / "config" / "thesis.yaml")):
        for mass, height in BODIES[:1] if a.quick else BODIES:
            for integrator, substeps in INTEGRATORS[:1] if a.quick else INTEGRATORS:
                r = run(preset, mass, height, integrator, substeps, a.cycles)
                cells = [f"{r[k]:.3g}" if isinstance(r[k], float) else str(r[k]) for k in cols]
                print(f"| {name} | {mass:g} kg / {height:.2f} m | {integrator} x{substeps} | " + " | ".join(cells) + " |",
                      flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
