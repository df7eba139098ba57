"""In-process runner: wires the stages tick by tick (the order the ROS graph follows) and
records every signal. ``python -m humanoid_gait.sim --cycles 2`` prints a summary."""
from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import numpy as np

from .config import load_config, parse_override
from .control.computed_torque import ComputedTorque
from .dynamics.plant import Plant
from .errors import GaitError, NumericalFailure
from .gait.phase_selector import PhaseSelector
from .gait.reference import ReferenceGenerator
from .gait.scaling import scaled_gait
from .model.names import JOINT_NAMES, KEY_POINTS, PHASES
from .model.parameters import WalkerParameters
from .model.tree import WalkerModel


def build_model(cfg: dict) -> WalkerModel:
    return WalkerModel.from_parameters(WalkerParameters.from_config(cfg["walker"]))


def build_stages(cfg: dict, model: WalkerModel | None = None, controller=None) -> SimpleNamespace:
    """The five stages of the loop, each a small object with explicit inputs and outputs.
    `controller` is a controller object or a spec for control.registry.load_controller;
    by default `simulation.controller` (the OPC)."""
    model = model or build_model(cfg)
    return SimpleNamespace(model=model, gait=scaled_gait(cfg["gait"], model.params.height),
                           **{name: build_stage(cfg, name, model, controller) for name in STAGES})


STAGES = ("controller", "plant", "selector", "reference", "torque")   # controller first, as before


def build_stage(cfg: dict, name: str, model: WalkerModel | None = None, controller=None):
    """One stage of build_stages (a node needs only its own: the plant alone solves the starting
    posture, the controller alone loads a plug-in)."""
    if name == "selector":
        return PhaseSelector.from_config(cfg["phase_selector"])
    if name in ("plant", "torque", "controller"):
        from .kernel_backend import prime
        prime()                        # the stage runs compiled kernels: load LAPACK now, not in tick 0
    model = model or build_model(cfg)
    gait = scaled_gait(cfg["gait"], model.params.height)
    if name == "plant":
        return Plant(model, cfg["simulation"], gait, cfg.get("contact"))
    if name == "reference":
        return ReferenceGenerator(gait, cfg["opc"], model.params.c_hat)
    if name == "torque":
        return ComputedTorque(model, cfg["computed_torque"], float(cfg["simulation"]["rank_tolerance"]),
                              cfg.get("contact"), float(cfg["simulation"]["dt"]),
                              float(cfg["phase_selector"]["heel_o1_distance"]))
    if name == "controller":
        if controller is None or isinstance(controller, str):
            from .control.registry import load_controller
            controller = load_controller(controller or cfg["simulation"]["controller"], model, cfg)
        return controller
    raise ValueError(f"unknown stage {name!r}; expected one of {STAGES}")


@dataclass
class Record:
    """Per-tick signals of a run (arrays with one row per tick)."""

    joint_names: tuple = JOINT_NAMES
    key_point_names: tuple = KEY_POINTS
    reaction_labels: tuple = ()
    rows: dict = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    wall_time: float = 0.0
    cycles: int = 0

    def append(self, **signals):
        for k, v in signals.items():
            self.rows.setdefault(k, []).append(v)

    def finish(self):
        for k, v in list(self.rows.items()):
            self.rows[k] = np.asarray(v)
        return self

    def __getitem__(self, key):
        return self.rows[key]

    def __contains__(self, key):
        return key in self.rows

    def save(self, path) -> None:
        """Every signal into one .npz (labels and status alongside)."""
        np.savez_compressed(path, joint_names=np.array(self.joint_names),
                            key_point_names=np.array(self.key_point_names),
                            reaction_labels=np.array(self.reaction_labels),
                            reference_labels=np.array(REF_LABELS),
                            status=self.status, message=self.message, **self.rows)

    @property
    def n_ticks(self) -> int:
        return len(self.rows.get("t", ()))


REF_LABELS = tuple(f"{p}.{a}" for p in ("O1", "heel", "G1") for a in "xyz")
"""Fixed layout of recorded references: O1, swing (SS) / pivot (DS, z only) heel, G1."""


def padded_reference(ref):
    """Reference -> (p, v) in the fixed 9-layout; entries a phase does not control are NaN."""
    p, v = np.full(9, np.nan), np.full(9, np.nan)
    idx = [REF_LABELS.index(lab) for lab in ref.labels]
    p[idx], v[idx] = ref.p_des, ref.v_des
    return p, v


def actual_outputs(points, phase) -> np.ndarray:
    """O1, the swing/pivot heel and G1 in the 9-layout."""
    heel = KEY_POINTS.index("A11") if phase in (0, 1) else KEY_POINTS.index("A10")
    return np.concatenate([points[0], points[heel], points[1]])


def tick_once(st: SimpleNamespace):
    """Tick k up to the torques (the plant then steps). Returns (phase, points, velocities,
    ref, u, T)."""
    pts = st.plant.key_points()
    phase = st.selector.select(st.plant.phase, pts)
    st.plant.set_phase(phase)
    pts = st.plant.key_points()
    vel = st.plant.key_point_velocities()
    ref = st.reference.update(st.plant.t, phase, pts, vel)
    u = st.controller.command(phase, st.plant.q, st.plant.qd, ref, pts)
    T = st.torque.compute(phase, st.plant.q, st.plant.qd, u)
    return phase, pts, vel, ref, u, T


class Simulation:
    def __init__(self, cfg: dict | None = None, controller=None):
        self.cfg = cfg if cfg is not None else load_config()
        self.stages = build_stages(self.cfg, controller=controller)

    def run(self, cycles: int | None = 2, duration: float | None = None,
            progress=None, max_duration: float | None = None) -> Record:
        """Run from the starting phase for `cycles` full gait cycles (a cycle ends when the
        start phase comes round again) or `duration` seconds of simulated time."""
        st = self.stages
        rec = Record(reaction_labels=st.plant.reaction_labels)
        start_phase = st.plant.phase
        if max_duration is None:
            max_duration = duration if duration is not None else 4.0 * max(cycles or 1, 1) + 2.0
        wall0 = time.perf_counter()
        prev_phase = start_phase
        completed = 0
        try:
            while True:
                if duration is not None and st.plant.t >= duration - 1e-9:
                    break
                if st.plant.t > max_duration:
                    rec.status, rec.message = "stalled", (
                        f"gait did not complete {cycles} cycles within {max_duration:.1f} s")
                    break
                t, tick = st.plant.t, st.plant.tick
                try:
                    phase, pts, vel, ref, u, T = tick_once(st)
                except (np.linalg.LinAlgError, FloatingPointError) as exc:
                    raise NumericalFailure(f"controller/torque stage: {exc}", tick,
                                           PHASES[st.plant.phase]) from exc
                if phase == start_phase and prev_phase != start_phase:
                    completed += 1
                    if cycles is not None and duration is None and completed >= cycles:
                        break
                prev_phase = phase
                q, qd = st.plant.q.copy(), st.plant.qd.copy()
                ref_p, ref_v = padded_reference(ref)
                now_p, _ = padded_reference(st.reference.desired_now(t))
                actual = actual_outputs(pts, phase)
                tracking = np.where(np.isnan(now_p), 0.0, actual - np.nan_to_num(now_p))
                out = st.plant.step(T)
                ground = np.zeros((2, 10))            # fx fy fz mx my mz copx copy copz contact
                for i, side in enumerate(("left", "right")):
                    w = out.ground.get(side)
                    if w is not None:
                        ground[i] = np.concatenate([w.force, w.moment, w.cop, [1.0]])
                rec.append(t=t, tick=tick, phase=phase, q=q, qd=qd, qdd=out.qdd, u=u,
                           torques=T, reactions=out.reactions, ground=ground, points=pts,
                           point_velocities=vel,
                           ref_p=ref_p, ref_v=ref_v, ref_dt=ref.dt, tracking_error=tracking,
                           loop_error=out.loop_error, loop_orientation_error=out.loop_orientation_error,
                           conditioning=out.conditioning)
                if progress is not None:
                    progress(t, phase, completed)
        except GaitError as exc:
            rec.status, rec.message = "failed", str(exc)
        rec.cycles = completed
        rec.wall_time = time.perf_counter() - wall0
        return rec.finish()


def summarize(rec: Record, dt: float = 0.01) -> dict:
    t = rec["t"]
    ph = rec["phase"]
    pts = rec["points"]
    changes = [PHASES[ph[0]]] + [PHASES[b] for a, b in zip(ph[:-1], ph[1:]) if a != b]
    o1 = pts[:, 0]
    dist = o1[-1, 0] - o1[0, 0]
    dur = t[-1] + dt - t[0]
    peak = np.abs(rec["torques"]).max(axis=0)
    return {
        "status": rec.status, "message": rec.message, "ticks": rec.n_ticks,
        "cycles": rec.cycles, "duration_s": dur, "phases": changes,
        "distance_m": dist, "speed_mps": dist / dur if dur > 0 else 0.0,
        "o1_z_min": o1[:, 2].min(), "o1_z_max": o1[:, 2].max(),
        "peak_torque": dict(zip(JOINT_NAMES, peak)),
        "wall_time_s": rec.wall_time, "real_time_factor": dur / rec.wall_time if rec.wall_time else 0.0,
        "max_loop_error_m": float(rec["loop_error"].max()),
        "tracking_rms_m": dict(zip(REF_LABELS, np.sqrt(np.mean(rec["tracking_error"] ** 2, axis=0)))),
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m humanoid_gait.sim",
                                 description="Run the walker in-process and print a summary.")
    ap.add_argument("--cycles", type=int, default=2)
    ap.add_argument("--params", help="ROS 2 parameter file overriding config/walker.yaml")
    ap.add_argument("--save", metavar="NPZ", help="write every per-tick signal to this file")
    ap.add_argument("--controller", help="control law: opc | resolved_acceleration | "
                                         "package.module:Class | entry-point name")
    ap.add_argument("overrides", nargs="*", help="key:=value overrides (dotted keys)")
    a = ap.parse_args(argv)
    cfg = load_config(a.params, dict(parse_override(o) for o in a.overrides))
    rec = Simulation(cfg, controller=a.controller).run(cycles=a.cycles)
    if a.save:
        rec.save(a.save)
    s = summarize(rec, cfg["simulation"]["dt"])
    for k, v in s.items():
        if k in ("peak_torque", "tracking_rms_m"):
            v = ", ".join(f"{n}={x:.4g}" for n, x in v.items())
        elif k == "phases":
            v = " ".join(v)
        print(f"{k:18s} {v}")
    return 0 if rec.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
