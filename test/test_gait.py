"""A sustainable gait: the whole loop (selector, references, OPC, computed torque, plant)
walks 10 gait cycles from the LDS start, for every body size a user may set."""
import numpy as np
import pytest

from humanoid_gait.config import load_config
from humanoid_gait.model.names import JOINT_NAMES
from humanoid_gait.model.phases import PHASES
from humanoid_gait.sim import Simulation

THESIS_TWO_CYCLES_S = 1.77


def phase_runs(phase):
    """[(phase, first tick, end tick)] of consecutive equal phases."""
    starts = [0] + [k for k in range(1, len(phase)) if phase[k] != phase[k - 1]]
    ends = starts[1:] + [len(phase)]
    return [(int(phase[a]), a, b) for a, b in zip(starts, ends)]


def check_gait(rec, cfg, cycles, label):
    h_ref = cfg["gait"]["reference_height"]
    k = cfg["walker"]["height"] / h_ref
    o1_line = cfg["gait"]["o1_height"] * k
    assert rec.status == "ok", rec.message
    assert rec.cycles >= cycles
    for key in ("q", "qd", "qdd", "u", "torques", "reactions", "ground", "points"):
        assert np.all(np.isfinite(rec[key])), key
    runs = phase_runs(rec["phase"])
    seq = [r[0] for r in runs]
    assert seq[0] == 0
    assert all(b == (a + 1) % 4 for a, b in zip(seq[:-1], seq[1:])), [PHASES[s] for s in seq]
    assert len(seq) >= 4 * cycles
    pts, vel = rec["points"], rec["point_velocities"]
    z = pts[:, 0, 2]
    assert np.all(np.abs(z - o1_line) < 0.03), (z.min(), z.max())
    ground = rec["ground"]
    contact = ground[:, :, 9] > 0
    assert np.all(ground[:, :, 2][contact] > 0.0), "a foot in contact pulls on the ground"
    clearances, touchdowns = [], []
    for ph, a, b in runs:
        if ph in (1, 3) and b < len(rec["phase"]):          # complete single-support phases
            heel = 3 if ph == 1 else 2                       # A11 swings in LSS, A10 in RSS
            clearances.append(pts[(a + b) // 2, heel, 2])
            touchdowns.append(vel[b - 1, heel, 2])
    assert min(clearances) >= 0.03 * k, clearances
    assert max(abs(v) for v in touchdowns) < 0.1, touchdowns
    # forward progress per full gait cycle (LDS start to LDS start)
    lds = [a for ph, a, b in runs if ph == 0]
    per_cycle = np.diff(pts[lds, 0, 0])
    g = cfg["gait"]
    stride = 2 * g["footstep_length"] if g["reference"] == "preview" else g["step_length"]
    assert np.all(np.abs(per_cycle - stride * k) < 0.1 * k), per_cycle
    dt = cfg["simulation"]["dt"]
    two = (lds[2] - lds[0]) * dt if len(lds) > 2 else float("nan")
    peak = np.abs(rec["torques"]).max(axis=0)
    cadence = 2 * 60.0 / (np.mean(np.diff(lds)) * dt)
    print(f"\n[{label}] {rec.cycles} cycles, {len(seq)} phases, progress/cycle "
          f"{per_cycle.mean():.3f} m (step {per_cycle.mean() / 2:.3f} m), cadence {cadence:.0f} "
          f"steps/min; two cycles {two:.2f} s (thesis {THESIS_TWO_CYCLES_S} s); O1 z "
          f"[{z.min():.4f}, {z.max():.4f}] m; min clearance {min(clearances):.3f} m; max "
          f"touchdown |vz| {max(abs(v) for v in touchdowns):.3f} m/s; min Fz "
          f"{ground[:, :, 2][contact].min():.0f} N")
    print("  peak |T| [N m]: " + ", ".join(f"{n}={v:.0f}" for n, v in zip(JOINT_NAMES, peak)))
    return per_cycle


def test_ten_gait_cycles_from_the_lds_start(cfg):
    rec = Simulation(cfg).run(cycles=10)
    check_gait(rec, cfg, 10, "56 kg, 1.60 m, euler")
    assert rec["loop_error"].max() < 1e-9


@pytest.mark.parametrize("mass,height", [(45.0, 1.45), (90.0, 1.45), (45.0, 1.90), (90.0, 1.90)])
def test_gait_is_sustainable_across_body_sizes(mass, height):
    cfg = load_config(None, {"walker.mass": mass, "walker.height": height})
    rec = Simulation(cfg).run(cycles=10)
    check_gait(rec, cfg, 10, f"{mass:.0f} kg, {height:.2f} m")


def test_gait_with_rk4_and_substeps():
    cfg = load_config(None, {"simulation.integrator": "rk4", "simulation.substeps": 2})
    rec = Simulation(cfg).run(cycles=10)
    check_gait(rec, cfg, 10, "rk4, 2 substeps")
    assert rec["loop_error"].max() < 1e-9


def test_euler_substeps_walk_too():
    cfg = load_config(None, {"simulation.substeps": 4})
    rec = Simulation(cfg).run(cycles=3)
    check_gait(rec, cfg, 3, "euler, 4 substeps")
