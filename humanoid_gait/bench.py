"""`humanoid-gait bench`: how fast the core and the ROS graph run, beside their targets.

    humanoid-gait bench [--quick] [--output bench.json] [--sections core,pinocchio,ros,realtime]
    python -m humanoid_gait.bench ...        python benchmarks/run_bench.py ...

Sections (all figures SI; the table prints each one beside its target with PASS/MISS):
  core       wall time of every 10 ms tick of the in-process runner (selector, reference, OPC,
             computed torque, plant with all reactions), timed with perf_counter around
             `sim.tick_once` + `plant.step`, grouped by phase type (SS, DS); real-time factor;
             per-stage split (select, set_phase, key points, reference, OPC, torque, plant step).
  pinocchio  on the states of that same run: the plant's direct dynamics with every reaction
             (ChainKinematics + solve.direct_dynamics) against Pinocchio doing the same work on the
             same model built from the body parameters (SS: ABA, then RNEA for the joint wrenches;
             DS: CRBA + RNEA + toe Jacobian KKT, then RNEA with the toe wrench for the joint wrenches).
  ros        lockstep ticks/s of the node graph (bringup, one process per node, recorder on) and
             `--composed`, beside an EMPTY pipeline of the same nodes, topics, message types, QoS
             and lockstep hops with no computation (the middleware floor; this module's own rclpy
             nodes, `python -m humanoid_gait.bench --empty-node ROLE`), processes and composed, in
             two kinds: its stages publish and read serialized CDR as ours do (the strict floor), or
             rclpy message objects (rclpy serialises and deserialises: the usual rclpy pipeline).
  realtime   the graph paced at 100 Hz (bringup --real-time), processes and composed: missed
             deadlines (the plant's own count), tick jitter |interval between tick starts - 10 ms|
             and the lag behind the 100 Hz grid, both from the arrival of /clock at a subscriber in
             its own process.
  footprint  (from the ros and realtime runs) peak RSS per node (VmHWM from /proc, polled while the
             processes live), bag bytes per simulated second, start-up time to the first tick.

Every ROS process gets ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST and a ROS domain of its own run
(one whose UDP ports nobody has bound). Children are ended by PID after a deadline.
"""
from __future__ import annotations

import argparse
import array
import datetime
import json
import math
import os
import platform
import random
import re
import resource
import shutil
import signal
import struct
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from .realtime import describe as describe_tuning, take_priority_from_env

PACKAGE_DIR = Path(__file__).resolve().parent
SCHEMA = "humanoid_gait.bench/1"
SECTIONS = ("core", "pinocchio", "ros", "realtime")
SS_PHASES, DS_PHASES = (1, 3), (0, 2)          # LSS, RSS / LDS, RDS (names.PHASES order)
TICK_PERIOD = 0.01                             # s, the graph's tick (100 Hz)
NS_PER_S = 1_000_000_000
POLL_PERIOD = 0.1                              # s between process polls of the supervisor
EXIT_GRACE = 10.0                              # s for a process to end after SIGINT before SIGKILL
DOMAIN_RANGE = range(102, 231)                 # the project's private-domain range (see test/ros_support.py)

# Targets (printed beside the figures, never asserted).
TARGET_CORE_TICK_S = 0.2e-3
TARGET_CORE_RTF = 50.0
TARGET_PINOCCHIO_RATIO = 10.0
TARGET_LOCKSTEP_RATIO = 1.5
TARGET_RT_MISSES = 0
TARGET_RT_P99_JITTER_S = 1.0e-3
TARGET_NODE_RSS_B = 150e6
TARGET_BAG_B_PER_SIM_S = 1e6

DEFAULTS = {        # full / quick
    "cycles": (10, 1), "ros_seconds": (10.0, 1.0), "rt_seconds": (60.0, 3.0), "repeats": (2, 1),
    "core_passes": (3, 1),
    "startup_timeout": (60.0, 30.0), "rt_composed": (True, False),
}


# =============================================================================================
# small helpers
# =============================================================================================
def _stats(values) -> dict:
    """median, p95, p99, mean, max, n of a sample (seconds stay seconds)."""
    v = np.asarray(values, dtype=float)
    if v.size == 0:
        return {"n": 0, "median": None, "p95": None, "p99": None, "mean": None, "max": None}
    return {"n": int(v.size), "median": float(np.median(v)), "p95": float(np.percentile(v, 95)),
            "p99": float(np.percentile(v, 99)), "mean": float(v.mean()), "max": float(v.max())}


def _finite(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _clean(obj):
    """JSON-safe: NaN/inf -> None, numpy scalars -> Python."""
    if isinstance(obj, dict):
        return {str(k): _clean(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_clean(v) for v in obj]
    if isinstance(obj, np.generic):
        obj = obj.item()
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def _ms(seconds) -> str:
    return "—" if seconds is None else f"{1e3 * seconds:.3f} ms"


def _say(text: str) -> None:
    print(f"[bench] {text}", flush=True)


def cpu_idle_fraction(window: float = 1.0) -> float | None:
    """Share of CPU time idle over `window` s (/proc/stat): how quiet the machine was."""
    def sample():
        fields = [int(x) for x in Path("/proc/stat").read_text().split("\n", 1)[0].split()[1:9]]
        return sum(fields), fields[3] + fields[4]
    try:
        total0, idle0 = sample()
        time.sleep(window)                          # the measurement window (no synchronisation)
        total1, idle1 = sample()
    except (OSError, ValueError):
        return None
    return (idle1 - idle0) / (total1 - total0) if total1 > total0 else None


def machine_info() -> dict:
    cpu = "unknown"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        cpu = platform.processor() or "unknown"
    info = {
        "cpu_model": cpu, "logical_cpus": os.cpu_count(),
        "usable_cpus": len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else os.cpu_count(),
        "platform": platform.platform(), "python": platform.python_version(), "numpy": np.__version__,
        "load_average_at_start": list(os.getloadavg()) if hasattr(os, "getloadavg") else None,
        "cpu_idle_at_start": cpu_idle_fraction(),
        "blas_threads": {k: os.environ.get(k) for k in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS")},
    }
    from importlib import metadata
    for dist, key in (("pin", "pinocchio"), ("ros-jazzy-rclpy", "rclpy"), ("rclpy", "rclpy")):
        if key in info:
            continue
        try:
            info[key] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            pass
    try:
        root = PACKAGE_DIR.parent
        head = subprocess.run(["git", "-C", str(root), "rev-parse", "--short", "HEAD"], capture_output=True,
                              text=True, timeout=5)
        if head.returncode == 0:
            dirty = subprocess.run(["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
                                   capture_output=True, text=True, timeout=5).stdout.strip()
            info["git_commit"] = head.stdout.strip() + ("+dirty" if dirty else "")
    except (OSError, subprocess.SubprocessError):
        pass
    return info


# =============================================================================================
# 1. core tick
# =============================================================================================
def _timed(bound, name: str, current: dict):
    clock = time.perf_counter

    def call(*args, **kwargs):
        t0 = clock()
        try:
            return bound(*args, **kwargs)
        finally:
            current[name] += clock() - t0
    return call


class _TimedStage:
    """A stage object (one that refuses new attributes, e.g. a frozen dataclass) seen through a
    proxy whose timed methods are its own attributes; anything else reads through."""

    def __init__(self, stage, timed: dict, current: dict):
        object.__setattr__(self, "_stage", stage)
        for method, name in timed.items():
            object.__setattr__(self, method, _timed(getattr(stage, method), name, current))

    def __getattr__(self, name):
        return getattr(self._stage, name)

    def __setattr__(self, name, value):
        setattr(self._stage, name, value)


class StageTimer:
    """Times the stage calls of `sim.tick_once` (and the plant's step) and sums them per tick: the
    methods are shadowed on the stage instance (the plant, whose attributes tick_once also reads), or
    the stage is put behind a proxy (frozen stages, only called). About 0.4 us per timed call, 8
    calls per tick."""

    TIMED = {"selector": {"select": "select"},
             "plant": {"set_phase": "set_phase", "key_points": "key_points",
                       "key_point_velocities": "key_points", "step": "plant_step"},
             "reference": {"update": "reference"}, "controller": {"command": "opc"},
             "torque": {"compute": "computed_torque"}}
    NAMES = ("select", "set_phase", "key_points", "reference", "opc", "computed_torque", "plant_step")

    def __init__(self, stages):
        self.current = dict.fromkeys(self.NAMES, 0.0)
        self.samples: dict[str, dict[str, list]] = {n: {"SS": [], "DS": []} for n in self.NAMES}
        self.stages = SimpleNamespace(**vars(stages))
        for attr, timed in self.TIMED.items():
            stage = getattr(stages, attr)
            wrappers = {m: _timed(getattr(stage, m), name, self.current) for m, name in timed.items()}
            try:
                for method, wrapper in wrappers.items():
                    setattr(stage, method, wrapper)
            except AttributeError:            # frozen: a proxy instead
                for method in wrappers:
                    stage.__dict__.pop(method, None)
                stage = _TimedStage(stage, timed, self.current)
            setattr(self.stages, attr, stage)

    def begin(self) -> None:
        for name in self.NAMES:
            self.current[name] = 0.0

    def commit(self, phase_type: str) -> None:
        for name in self.NAMES:
            self.samples[name][phase_type].append(self.current[name])


def _core_pass(cfg: dict, cycles: int, collect_states: bool) -> dict:
    """One in-process run of `cycles` gait cycles, every tick timed (see run_core)."""
    from .errors import GaitError
    from .sim import build_stages, tick_once

    raw = build_stages(cfg)
    timer = StageTimer(raw)
    st = timer.stages                   # the same stages, their calls timed
    plant = raw.plant
    start_phase = previous = plant.phase
    completed = 0
    max_duration = 4.0 * max(cycles, 1) + 2.0
    walls, types, switched, states = [], [], [], []
    status, message = "ok", ""
    clock = time.perf_counter
    try:
        while True:
            if plant.t > max_duration:
                status, message = "stalled", f"{cycles} gait cycles not completed within {max_duration:.1f} s"
                break
            phase_before = plant.phase
            timer.begin()
            t0 = clock()
            phase, _pts, _vel, _ref, _u, torques = tick_once(st)
            t1 = clock()
            if phase == start_phase and previous != start_phase:
                completed += 1
                if completed >= cycles:
                    break                       # as the runner: this tick is not stepped
            previous = phase
            if collect_states:
                state = (int(phase), plant.q.copy(), plant.qd.copy(), plant.root_origin.copy(),
                         np.array(torques, dtype=float))
            t2 = clock()
            st.plant.step(torques)
            t3 = clock()
            kind = "SS" if phase in SS_PHASES else "DS"
            walls.append((t1 - t0) + (t3 - t2))
            types.append(kind)
            switched.append(phase != phase_before)
            timer.commit(kind)
            if collect_states:
                states.append(state)
    except GaitError as exc:
        status, message = "failed", str(exc)
    return {"walls": np.asarray(walls), "types": np.asarray(types), "switched": np.asarray(switched, dtype=bool),
            "states": states, "status": status, "message": message, "cycles": completed, "timer": timer,
            "dt": plant.dt, "integrator": plant.integrator, "substeps": plant.substeps}


def run_core(cfg: dict, cycles: int, collect_states: bool = True, passes: int = 1) -> tuple[dict, list]:
    """Run `cycles` gait cycles tick by tick, `passes` times; time each tick. The run is
    deterministic, so tick i is the same work in every pass: the figures use each tick's fastest
    pass (timeit's best-of-N, which takes out this VM's run-to-run drift of up to 2x); every pass's
    own real-time factor is kept beside them. Returns (result, states), states =
    [(phase, q, qd, root_origin, torques)] at the moment of each plant step (first pass)."""
    runs = [_core_pass(cfg, cycles, collect_states and i == 0) for i in range(max(passes, 1))]
    first = runs[0]
    same = all(len(r["walls"]) == len(first["walls"]) and np.array_equal(r["types"], first["types"]) for r in runs)
    walls_a = np.min(np.vstack([r["walls"] for r in runs]), axis=0) if same else first["walls"]
    best = min(runs, key=lambda r: float(r["walls"].sum())) if same else first
    types_a, switched_a, dt = first["types"], first["switched"], first["dt"]
    total = float(walls_a.sum()) if walls_a.size else float("nan")
    timer = best["timer"]
    result = {
        "status": first["status"], "message": first["message"], "cycles": first["cycles"],
        "ticks": int(walls_a.size), "passes": len(runs), "per_tick_best_of_passes": same,
        "sim_s": walls_a.size * dt, "wall_s": total,
        "real_time_factor": walls_a.size * dt / total if walls_a.size else float("nan"),
        "pass_real_time_factors": [float(len(r["walls"]) * dt / r["walls"].sum()) if len(r["walls"]) else None
                                   for r in runs],
        "tick_s": {"all": _stats(walls_a), "SS": _stats(walls_a[types_a == "SS"]),
                   "DS": _stats(walls_a[types_a == "DS"]), "switch": _stats(walls_a[switched_a])},
        "stage_median_s": {name: {k: (float(np.median(v)) if v else None) for k, v in by_type.items()}
                           for name, by_type in timer.samples.items()},
        "stage_mean_s": {name: float(np.mean(by_type["SS"] + by_type["DS"])) if by_type["SS"] + by_type["DS"] else None
                         for name, by_type in timer.samples.items()},
        "integrator": first["integrator"], "substeps": first["substeps"],
        "note": "tick = sim.tick_once (selector, set_phase, key points, reference, OPC, computed torque) "
                "+ plant.step (direct dynamics with all reactions, integration, loop projection); "
                "recording excluded",
    }
    return result, first["states"]


def profile_core(cfg: dict, cycles: int, top: int = 25) -> dict:
    """cProfile of the core ticks (`cycles` gait cycles); the top functions by own time."""
    import cProfile
    import pstats
    prof = cProfile.Profile()
    prof.enable()
    res, _ = run_core(cfg, cycles, collect_states=False)
    prof.disable()
    stats = pstats.Stats(prof)
    ticks = max(res["ticks"], 1)
    rows = []
    for (path, line, func), (cc, nc, tt, ct, _callers) in stats.stats.items():
        rows.append({"function": func, "where": f"{_short_path(path)}:{line}", "calls": nc,
                     "calls_per_tick": nc / ticks, "own_s": tt, "cumulative_s": ct,
                     "own_us_per_tick": 1e6 * tt / ticks, "cumulative_us_per_tick": 1e6 * ct / ticks})
    total = sum(r["own_s"] for r in rows)
    by_own = sorted(rows, key=lambda r: -r["own_s"])[:top]
    by_cum = sorted((r for r in rows if "humanoid_gait" in r["where"] and "bench.py" not in r["where"]),
                    key=lambda r: -r["cumulative_s"])[:top]
    for r in by_own:
        r["own_share"] = r["own_s"] / total if total else None
    return {"ticks": res["ticks"], "profiled_wall_s": total, "top_own": by_own, "top_cumulative_core": by_cum,
            "note": "cProfile adds per-call overhead; shares, not absolute times, are the point"}


def _short_path(path: str) -> str:
    marker = "humanoid_gait"
    if marker in path:
        return path[path.rindex(marker):]
    return path.replace(sys.prefix, "<prefix>") if path.startswith(sys.prefix) else path


# =============================================================================================
# 2. against Pinocchio
# =============================================================================================
def pinocchio_chain(p, phase: str):
    """Pinocchio model of phase 'LDS' | 'LSS' | 'RDS' | 'RSS' built from WalkerParameters p (not from
    the project's tree); see humanoid_gait.pinocchio_chain. Returns (model, thetas in model order,
    toe frame id or None)."""
    from humanoid_gait.pinocchio_chain import build_chain
    return build_chain(p, phase)


class PinocchioPhase:
    """Pinocchio doing the plant's work for one phase: accelerations and every joint wrench.

    SS: `aba`, then `rnea` (the joint wrenches, in data.f). DS, two ways: Pinocchio's own
    `constraintDynamics` with a 6-D weld of the toe joint (LOCAL frame), then `rnea` with the toe
    wrench as external force (the joint wrenches); and the KKT of test/pinocchio_reference.py
    (crba + rnea + toe Jacobian, assembled and solved in numpy), then the same `rnea`. Each returns
    (a, tau from the wrench pass), the latter equal to the applied torques."""

    def __init__(self, params, phase_name: str):
        import pinocchio as pin
        self.pin = pin
        self.model, self.thetas, self.toe_frame = pinocchio_chain(params, phase_name)
        self.data = self.model.createData()
        self.nv = self.model.nv
        if self.toe_frame is not None:
            frame = self.model.frames[self.toe_frame]
            self.toe_joint = frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent
            self.fext = pin.StdVec_Force()
            for _ in range(self.model.njoints):
                self.fext.append(pin.Force.Zero())
            self.kkt_matrix = np.zeros((self.nv + 6, self.nv + 6))
            weld = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, self.model, self.toe_joint,
                                            pin.SE3.Identity(), pin.ReferenceFrame.LOCAL)
            self.welds = pin.StdVec_RigidConstraintModel()
            self.welds.append(weld)
            self.weld_data = pin.StdVec_RigidConstraintData()
            self.weld_data.append(weld.createData())
            self.cd_data = self.model.createData()
            pin.initConstraintDynamics(self.model, self.cd_data, self.welds, self.weld_data)
            self.prox = pin.ProximalSettings(1e-12, 0.0, 1)      # mu = 0: the exact KKT, one pass

    def solve(self, q, v, tau):
        """SS: aba + rnea; DS: constraintDynamics + rnea."""
        pin, m = self.pin, self.model
        if self.toe_frame is None:
            d = self.data
            a = pin.aba(m, d, q, v, tau)
            return a, pin.rnea(m, d, q, v, a)             # joint wrenches in d.f
        d = self.cd_data
        a = pin.constraintDynamics(m, d, q, v, tau, self.welds, self.weld_data, self.prox)
        lam = d.lambda_c                                  # toe wrench, LOCAL frame of the toe joint
        self.fext[self.toe_joint] = pin.Force(lam[:3], lam[3:])
        return a, pin.rnea(m, d, q, v, a, self.fext)      # joint wrenches in d.f

    def solve_kkt(self, q, v, tau):
        """DS as test/pinocchio_reference.py: the KKT system assembled and solved in numpy."""
        pin, m, d = self.pin, self.model, self.data
        nv = self.nv
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        b = pin.rnea(m, d, q, v, np.zeros(nv))
        pin.computeJointJacobians(m, d, q)
        pin.forwardKinematics(m, d, q, v, np.zeros(nv))
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, self.toe_frame, pin.LOCAL_WORLD_ALIGNED)
        gamma = pin.getFrameClassicalAcceleration(m, d, self.toe_frame, pin.LOCAL_WORLD_ALIGNED).vector
        K = self.kkt_matrix
        K[:nv, :nv] = M
        K[:nv, nv:] = -J.T
        K[nv:, :nv] = J
        K[nv:, nv:] = 0.0
        sol = np.linalg.solve(K, np.concatenate([tau - b, -gamma]))
        a, lam = sol[:nv], sol[nv:]
        R = d.oMi[self.toe_joint].rotation
        self.fext[self.toe_joint] = pin.Force(R.T @ lam[:3], R.T @ lam[3:])
        return a, pin.rnea(m, d, q, v, a, self.fext)


def _time_pass(states, fn, repeats: int) -> list[float]:
    """Per-state wall time of fn(state), the best of `repeats` passes over all states (each pass
    in order, so each function runs warm, as it would in its own loop)."""
    clock = time.perf_counter
    best = [math.inf] * len(states)
    for _ in range(repeats):
        for i, st in enumerate(states):
            t0 = clock()
            fn(st)
            best[i] = min(best[i], clock() - t0)
    return best


def run_pinocchio(cfg: dict, states: list, repeats: int = 2) -> dict:
    """The plant's direct dynamics and Pinocchio's on the same states, median per phase type."""
    try:
        import pinocchio
    except ImportError as exc:
        return {"status": "skipped", "message": f"pinocchio is not installed ({exc})"}
    from .dynamics.kinematics import ChainKinematics
    from .dynamics.plant import compiled_direct_dynamics
    from .dynamics.solve import direct_dynamics
    from .model.phases import PHASES
    from .sim import build_model

    model = build_model(cfg)
    params = model.params
    rtol = float(cfg["simulation"]["rank_tolerance"])
    gravity = params.gravity
    pins = {}
    for ph, name in enumerate(PHASES):
        pp = PinocchioPhase(params, name)
        chain = model.chain(name)
        if tuple(pp.thetas) != tuple(chain.thetas):
            return {"status": "skipped",
                    "message": f"{name}: Pinocchio chain order {pp.thetas} differs from the core's {chain.thetas}"}
        pins[ph] = (pp, chain, np.asarray(chain.active))

    def ours(st):
        phase, q, qd, _root, T = st
        return compiled_direct_dynamics(model, phase, q, qd, T, rtol)

    def ours_general(st):
        phase, q, qd, root, T = st
        chain = pins[phase][1]
        return direct_dynamics(model, ChainKinematics(model, chain, q, qd, root), T, gravity, rtol)[0]

    def theirs(st, kkt=False):
        phase, q, qd, _root, T = st
        pp, _chain, idx = pins[phase]
        return (pp.solve_kkt if kkt else pp.solve)(q[idx], qd[idx], T[idx])

    out = {"status": "ok", "states": len(states), "pinocchio": pinocchio.__version__, "repeats": repeats}
    for kind, phases in (("SS", SS_PHASES), ("DS", DS_PHASES)):
        sel = [st for st in states if st[0] in phases]
        if not sel:
            out[kind] = {"ours_s": _stats([]), "pinocchio_s": _stats([]), "ratio_median": None}
            continue
        t_ours = _time_pass(sel, ours, repeats)
        t_pin = _time_pass(sel, theirs, repeats)
        t_general = _time_pass(sel, ours_general, repeats)
        entry = {"ours_s": _stats(t_ours), "pinocchio_s": _stats(t_pin), "ours_general_s": _stats(t_general),
                 "pinocchio_method": "aba + rnea" if kind == "SS" else "constraintDynamics (6-D toe weld) + rnea"}
        entry["ratio_median"] = entry["ours_s"]["median"] / entry["pinocchio_s"]["median"]
        if kind == "DS":
            t_kkt = _time_pass(sel, lambda st: theirs(st, kkt=True), repeats)
            entry["pinocchio_kkt_s"] = _stats(t_kkt)
            entry["ratio_median_kkt"] = entry["ours_s"]["median"] / entry["pinocchio_kkt_s"]["median"]
        # agreement on the same states (not timed)
        err_qdd = err_tau = err_kkt = 0.0
        for st in sel:
            phase, q, qd, root, T = st
            idx = pins[phase][2]
            ok, qdd_ours, *_ = ours(st)
            if not ok:                          # handed to the reference path (rank deficient)
                qdd_ours = ours_general(st).qdd[idx]
            a, tau = theirs(st)
            scale = max(float(np.max(np.abs(a))), 1.0)
            err_qdd = max(err_qdd, float(np.max(np.abs(qdd_ours - a))) / scale)
            err_tau = max(err_tau, float(np.max(np.abs(tau - T[idx]))) / max(float(np.max(np.abs(T[idx]))), 1.0))
            if kind == "DS":
                a_kkt, _ = theirs(st, kkt=True)
                err_kkt = max(err_kkt, float(np.max(np.abs(qdd_ours - a_kkt))) / scale)
        entry["max_rel_diff_qdd"] = err_qdd
        entry["max_rel_residual_tau"] = err_tau
        if kind == "DS":
            entry["max_rel_diff_qdd_kkt"] = err_kkt
        out[kind] = entry
    out["note"] = ("ours = the plant's compiled direct dynamics (plant.compiled_direct_dynamics: kinematics, "
                   "q̈, every joint force and reaction moment, joint moments, ground wrenches and CoP) in one call; "
                   "ours_general = ChainKinematics + solve.direct_dynamics (the reference path); Pinocchio SS = aba + rnea, DS = constraintDynamics + rnea with the "
                   "toe wrench (also the numpy KKT of test/pinocchio_reference.py); both called from Python, "
                   f"each in its own pass over the same states, best of {repeats} per state")
    return out


# =============================================================================================
# process supervision (no rclpy in the supervising process)
# =============================================================================================
def _bound_udp_ports() -> set[int]:
    ports = set()
    for table in ("/proc/net/udp", "/proc/net/udp6"):
        try:
            lines = Path(table).read_text().splitlines()[1:]
        except OSError:
            continue
        for line in lines:
            parts = line.split()
            if len(parts) > 1 and ":" in parts[1]:
                ports.add(int(parts[1].rsplit(":", 1)[1], 16))
    return ports


_taken_domains: set[int] = set()


def pick_domain_id() -> int:
    """A ROS domain nobody on this machine uses now (no bound UDP port in its range of 250, RTPS
    default port mapping), not used before by this bench, from the project's private range."""
    rng = random.Random(os.getpid() * 7919 + time.monotonic_ns())
    candidates = [d for d in DOMAIN_RANGE if d not in _taken_domains]
    rng.shuffle(candidates)
    ports = _bound_udp_ports()
    for d in candidates:
        base = 7400 + 250 * d
        if not any(base <= p < base + 250 for p in ports):
            _taken_domains.add(d)
            return d
    raise RuntimeError("no free ROS domain id in 102..230")


def ros_environment(domain_id: int, executor: str | None) -> dict[str, str]:
    env = dict(os.environ)
    env["ROS_DOMAIN_ID"] = str(domain_id)
    env["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    env["PYTHONUNBUFFERED"] = "1"
    env.setdefault("RCUTILS_LOGGING_BUFFERED_STREAM", "1")
    profile = PACKAGE_DIR / "nodes" / "fastdds_fast_discovery.xml"
    if profile.is_file():                       # the graph's discovery profile, for the floor too
        env.setdefault("FASTRTPS_DEFAULT_PROFILES_FILE", str(profile))
    if executor:
        env["HUMANOID_GAIT_EXECUTOR"] = executor
    return env


def _read_stat(pid: int):
    """(state, ppid, start time in clock ticks) of a process, or None."""
    try:
        text = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return None
    fields = text[text.rindex(")") + 2:].split()
    return fields[0], int(fields[1]), int(fields[19])


def _process_name(pid: int) -> str:
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        args = [a.decode(errors="replace") for a in args if a]
    except OSError:
        return f"pid{pid}"
    for i, a in enumerate(args):
        if a == "-m" and i + 1 < len(args):
            module = args[i + 1]
            if module.startswith("humanoid_gait.nodes."):
                return module.rsplit(".", 1)[1]
            if module == "humanoid_gait.bringup":
                return "bringup"
            if module == "humanoid_gait.bench":
                if "--empty-node" in args:
                    return "empty_" + args[args.index("--empty-node") + 1]
                if "--clock-probe" in args:
                    return "clock_probe"
            return module
    return Path(args[0]).name if args else f"pid{pid}"


class ProcessTree:
    """The descendants of some root processes, found from /proc and followed while they live:
    name, peak RSS (VmHWM, read at every poll; the last read before exit is the peak), so that
    leftovers can be ended by PID (start time checked against PID reuse)."""

    def __init__(self, roots):
        self.procs: dict[int, dict] = {}
        self._last_scan = 0.0
        for pid in roots:
            self._add(pid)

    def _add(self, pid: int) -> None:
        st = _read_stat(pid)
        if st is not None and pid not in self.procs:
            self.procs[pid] = {"name": _process_name(pid), "start": st[2], "peak_kb": 0, "alive": True}

    def _scan(self) -> None:
        children: dict[int, list[int]] = {}
        for entry in os.scandir("/proc"):
            if entry.name.isdigit():
                st = _read_stat(int(entry.name))
                if st is not None:
                    children.setdefault(st[1], []).append(int(entry.name))
        stack = [p for p, info in self.procs.items() if info["alive"]]
        while stack:
            for child in children.get(stack.pop(), ()):
                if child not in self.procs:
                    self._add(child)
                    stack.append(child)

    def poll(self, force_scan: bool = False) -> None:
        now = time.monotonic()
        if force_scan or now - self._last_scan > 0.5:
            self._last_scan = now
            self._scan()
        for pid, info in self.procs.items():
            if not info["alive"]:
                continue
            st = _read_stat(pid)
            if st is None or st[2] != info["start"] or st[0] in ("Z", "X"):
                info["alive"] = False
                continue
            if info["name"].startswith("pid") or info["name"] == "python":
                info["name"] = _process_name(pid)
            try:
                for line in Path(f"/proc/{pid}/status").read_text().splitlines():
                    if line.startswith("VmHWM:"):
                        info["peak_kb"] = max(info["peak_kb"], int(line.split()[1]))
                        break
            except OSError:
                info["alive"] = False

    def rename(self, names: dict[int, str]) -> None:
        """Names by PID (e.g. the ROS node names bringup reports)."""
        for pid, name in names.items():
            if pid in self.procs:
                self.procs[pid]["name"] = name

    def peak_rss_bytes(self) -> dict[str, float]:
        out: dict[str, float] = {}
        for info in self.procs.values():
            if info["peak_kb"]:
                out[info["name"]] = max(out.get(info["name"], 0.0), info["peak_kb"] * 1024.0)
        return out

    def kill_alive(self) -> list[str]:
        """SIGKILL every followed process still alive (by PID). Returns their names."""
        self.poll()
        killed = []
        for pid, info in self.procs.items():
            if info["alive"]:
                try:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(f"{info['name']} ({pid})")
                except ProcessLookupError:
                    pass
        self.poll()
        return killed


def _wait_all(procs: list[subprocess.Popen], tree: ProcessTree, deadline: float) -> bool:
    """Poll until every process has exited (True) or the deadline passes (False). On Ctrl-C every
    followed process is ended (by PID) before the interrupt goes on."""
    try:
        return _poll_exit(procs, tree, deadline)
    except KeyboardInterrupt:
        for p in procs:
            if p.poll() is None:
                p.send_signal(signal.SIGINT)
        tree.kill_alive()
        raise


def _poll_exit(procs: list[subprocess.Popen], tree: ProcessTree, deadline: float) -> bool:
    while True:
        tree.poll()
        running = [p for p in procs if p.poll() is None]
        if not running:
            return True
        if time.monotonic() > deadline:
            return False
        try:
            running[0].wait(timeout=POLL_PERIOD)
        except subprocess.TimeoutExpired:
            pass


def _end(procs: list[subprocess.Popen], tree: ProcessTree) -> list[str]:
    """SIGINT, a grace period, then SIGKILL of everything followed."""
    for p in procs:
        if p.poll() is None:
            p.send_signal(signal.SIGINT)
    _wait_all(procs, tree, time.monotonic() + EXIT_GRACE)
    killed = tree.kill_alive()
    for p in procs:
        try:
            p.wait(timeout=5)
        except subprocess.TimeoutExpired:
            pass
    return killed


def _tail(path: Path, n: int = 2000) -> str:
    try:
        return path.read_text(errors="replace")[-n:]
    except OSError:
        return ""


# =============================================================================================
# 3-5. the ROS graph (bringup), the empty pipeline, real time, footprint
# =============================================================================================
BRINGUP_OPTIONS: set[str] = set()      # the optional bringup flags this bringup has (from --help)


def bringup_available() -> tuple[bool, str]:
    import importlib.util
    if importlib.util.find_spec("rclpy") is None:
        return False, "rclpy is not installed"
    if importlib.util.find_spec("humanoid_gait.bringup") is None:
        return False, "humanoid_gait.bringup does not exist yet"
    try:
        out = subprocess.run([sys.executable, "-m", "humanoid_gait.bringup", "--help"], capture_output=True,
                             text=True, timeout=60)
    except subprocess.TimeoutExpired:
        return False, "`python -m humanoid_gait.bringup --help` did not answer within 60 s"
    if out.returncode != 0:
        return False, f"`python -m humanoid_gait.bringup --help` failed: {out.stderr.strip()[-300:]}"
    needed = ("--composed", "--seconds", "--real-time", "--domain-id", "--summary-json", "--bag-dir")
    missing = [o for o in needed if o not in out.stdout]
    if missing:
        return False, f"bringup lacks the options {missing}"
    BRINGUP_OPTIONS.update(o for o in ("--no-viz",) if o in out.stdout)
    return True, ""


class RosBench:
    def __init__(self, opts, work: Path):
        self.opts = opts
        self.work = work
        self.counter = 0

    def _name(self, label: str) -> str:
        self.counter += 1
        return f"{self.counter:02d}-{label}"

    # --- the graph -------------------------------------------------------------------------------
    def _start_probe(self, name: str, env: dict, probe_path: Path, budget: float, fifo: int = 0):
        """The /clock probe process, once it subscribes: (Popen, "") or (None, why not). `fifo`: its
        SCHED_FIFO priority (0: normal), as the graph's stages get in real time."""
        probe_log = self.work / f"{name}.probe.log"
        with open(probe_log, "wb") as log:
            pp = subprocess.Popen([sys.executable, "-m", "humanoid_gait.bench", "--clock-probe", str(probe_path),
                                   "--probe-timeout", f"{budget:g}"], env=_fifo_env(env, fifo),
                                  stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        limit = time.monotonic() + 60.0
        while b"probe ready" not in (probe_log.read_bytes() if probe_log.exists() else b""):
            if pp.poll() is not None or time.monotonic() > limit:
                _end([pp], ProcessTree([pp.pid]))
                return None, f"the /clock probe did not start: {_tail(probe_log)}"
            try:
                pp.wait(timeout=0.05)
            except subprocess.TimeoutExpired:
                pass
        return pp, ""

    def run_delivery_floor(self, label: str, seconds: float) -> dict:
        """The real-time floor at a subscriber: one process publishes /clock at 100 Hz the way the
        plant paces its ticks, nothing else runs; the same probe measures the jitter."""
        name = self._name(label)
        domain = pick_domain_id()
        env = ros_environment(domain, self.opts.executor)
        probe_path = self.work / f"{name}.probe.json"
        out = self.work / f"{name}.publisher.json"
        budget = self.opts.startup_timeout + seconds * 1.5 + 40.0
        latency_fd, fifo, tuning = graph_run_tuning(keep_latency=True)       # held for the run
        result = {"label": label, "run": name, "domain_id": domain, "sim_s_requested": seconds, "status": "failed",
                  "rt_tuning": tuning}
        try:
            pp, why = self._start_probe(name, env, probe_path, budget, fifo + 1 if fifo else 0)
            if pp is None:
                result["message"] = why
                return result
            log_path = self.work / f"{name}.publisher.log"
            with open(log_path, "wb") as log:
                launch = time.monotonic()
                pub = subprocess.Popen([sys.executable, "-m", "humanoid_gait.bench", "--clock-publisher",
                                        f"{seconds:g}", "--result", str(out)], env=_fifo_env(env, fifo),
                                       stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
            tree = ProcessTree([pub.pid, pp.pid])
            finished = _wait_all([pub, pp], tree, launch + budget)
            result["leftovers_killed"] = [] if finished else _end([pub, pp], tree)
        finally:
            if latency_fd is not None:
                os.close(latency_fd)
        if finished and pub.returncode == 0 and probe_path.exists() and out.exists():
            result.update(_probe_figures(json.loads(probe_path.read_text()), launch))
            result["start_lateness_s"] = json.loads(out.read_text()).get("start_lateness_s")
            result["status"] = "ok" if "jitter_s" in result else "failed"
        if result["status"] != "ok":
            result.setdefault("message", f"publisher exit {pub.returncode}: {_tail(log_path, 400)}")
        return result

    def run_graph(self, label: str, *, composed: bool, seconds: float, real_time: bool = False,
                  probe: bool = False, viz: bool = False, tuned: bool = False) -> dict:
        """One bringup run. `viz` False: without the visualizer node (the six nodes of the empty
        pipeline), if this bringup has one."""
        name = self._name(label)
        domain = pick_domain_id()
        env = ros_environment(domain, self.opts.executor)
        summary_path = self.work / f"{name}.summary.json"
        log_path = self.work / f"{name}.bringup.log"
        cmd = [sys.executable, "-m", "humanoid_gait.bringup", "--domain-id", str(domain),
               "--seconds", f"{seconds:g}", "--bag-dir", str(self.work), "--run-name", name,
               "--summary-json", str(summary_path), "--startup-timeout", f"{self.opts.startup_timeout:g}"]
        if composed:
            cmd.append("--composed")
        if real_time:
            cmd.append("--real-time")
        elif tuned:
            cmd.append("--rt-tuning")
        if not viz and "--no-viz" in BRINGUP_OPTIONS:
            cmd.append("--no-viz")
        if self.opts.walker_config:
            cmd += ["--walker-config", self.opts.walker_config]
        result = {"label": label, "run": name, "mode": "composed" if composed else "processes",
                  "real_time": real_time, "domain_id": domain, "sim_s_requested": seconds,
                  "visualizer": viz or "--no-viz" not in BRINGUP_OPTIONS,
                  "executor": self.opts.executor, "status": "failed"}
        procs: list[subprocess.Popen] = []
        probe_path = self.work / f"{name}.probe.json"
        ticks = seconds / TICK_PERIOD
        budget = self.opts.startup_timeout + (seconds * 1.5 if real_time else ticks / 20.0) + 40.0
        loop_probe_path = self.work / f"{name}.probe_loop.json"
        fifo = 0
        if probe:
            # the probe runs one SCHED_FIFO priority above the loop's processes (it measures delivery, not
            # the loop's own work queued ahead of it); a second one at the loop's priority measures that too
            _, fifo, result["probe_rt_tuning"] = graph_run_tuning() if real_time else (None, 0, None)
            probes = [(probe_path, fifo + 1 if fifo else 0)] + ([(loop_probe_path, fifo)] if fifo else [])
            for path, priority in probes:
                pp, why = self._start_probe(f"{name}.{path.stem.rsplit('.', 1)[-1]}", env, path, budget, priority)
                if pp is None:
                    _end(procs, ProcessTree([q.pid for q in procs]))
                    result["message"] = why
                    return result
                procs.append(pp)
            if fifo:
                result["probe_rt_tuning"] = dict(result["probe_rt_tuning"], fifo_priority=fifo + 1)
        with open(log_path, "wb") as log:
            launch = time.monotonic()
            proc = subprocess.Popen(cmd, env=env, stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        procs.insert(0, proc)
        tree = ProcessTree([p.pid for p in procs])
        finished = _wait_all([proc], tree, launch + budget)
        wall = time.monotonic() - launch
        killed = []
        if not finished:
            result["message"] = f"bringup did not finish within {budget:.0f} s (see {log_path})"
            killed = _end(procs, tree)
        else:
            if probe:                    # the probe ends by itself on the plant's report
                if not _wait_all(procs, tree, time.monotonic() + 15.0):
                    killed += _end(procs, tree)
            killed += tree.kill_alive()  # node processes left behind by bringup
        result["leftovers_killed"] = killed
        result["wall_s"] = wall
        result["peak_rss_bytes"] = tree.peak_rss_bytes()
        result["rusage_children_maxrss_bytes"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024.0
        output = _tail(log_path, 100_000)
        ready = re.search(r"all (\d+) nodes ready after ([0-9.]+) s", output)
        if ready:
            result["ready_after_s"] = float(ready.group(2))
        summary = {}
        if summary_path.exists():
            try:
                summary = json.loads(summary_path.read_text())
            except json.JSONDecodeError:
                pass
        if not summary:
            result.setdefault("message", f"no summary; bringup exit code {proc.returncode}; output: {output[-1500:]}")
            return result
        pids = summary.get("pids") or {}
        if pids:                         # name the node processes as ROS does
            tree.rename({int(pid): name for name, pid in pids.items()})
            result["peak_rss_bytes"] = tree.peak_rss_bytes()
        for key in ("ok", "failure", "stop_reason", "ticks", "t_end", "cycles", "ticks_per_s", "loop_wall_s",
                    "real_time_factor", "deadline_misses", "start_lateness_s", "first_tick_s", "bag_bytes", "recorded", "missing", "compression",
                    "rt_tuning", "sched",
                    "lockstep_errors", "exit_codes"):
            result[key] = summary.get(key)
        if summary.get("ready_s"):
            result["ready_after_s"] = max(summary["ready_s"].values())
        if summary.get("bag_bytes") and summary.get("t_end"):
            result["bag_bytes_per_sim_s"] = summary["bag_bytes"] / summary["t_end"]
        if probe and probe_path.exists():
            result.update(_probe_figures(json.loads(probe_path.read_text()), launch))
        if probe and fifo and loop_probe_path.exists():
            loop = _probe_figures(json.loads(loop_probe_path.read_text()), launch)
            result["loop_priority_jitter_s"] = loop.get("jitter_s")
            result["loop_priority_probe_fifo"] = fifo
        ok = bool(summary.get("ok")) and proc.returncode == 0
        result["status"] = "ok" if ok else "failed"
        if not ok:
            result.setdefault("message", summary.get("failure") or f"bringup exit code {proc.returncode}")
        return result

    # --- the empty pipeline ------------------------------------------------------------------
    def run_empty(self, label: str, *, composed: bool, ticks: int, typed: bool = False,
                  tuned: bool = False) -> dict:
        """One empty-pipeline run. `tuned`: as `bringup --rt-tuning` (the CPUs' wake-up latency held
        at 0 µs for the run, the stage processes at SCHED_FIFO, the recorder not), where permitted."""
        name = self._name(label)
        domain = pick_domain_id()
        env = ros_environment(domain, self.opts.executor)
        roles = ["all"] if composed else list(EMPTY_ROLES)
        result = {"label": label, "run": name, "mode": "composed" if composed else "processes",
                  "domain_id": domain, "ticks_requested": ticks, "executor": self.opts.executor,
                  "status": "failed"}
        latency_fd, fifo = None, 0
        if tuned:                                                   # the latency request held for the run
            latency_fd, fifo, result["rt_tuning"] = graph_run_tuning(keep_latency=True)
        procs, paths = [], {}
        launch = time.monotonic()
        for role in reversed(roles):                   # recorder first, plant last (as bringup)
            paths[role] = self.work / f"{name}.{role}.json"
            with open(self.work / f"{name}.{role}.log", "wb") as log:
                procs.append(subprocess.Popen(
                    [sys.executable, "-m", "humanoid_gait.bench", "--empty-node", role, "--empty-ticks", str(ticks),
                     "--result", str(paths[role]), "--startup-timeout", f"{self.opts.startup_timeout:g}"]
                    + (["--empty-typed"] if typed else []),
                    env=_fifo_env(env, fifo if role != "recorder" else 0), stdin=subprocess.DEVNULL, stdout=log,
                    stderr=subprocess.STDOUT))
        tree = ProcessTree([p.pid for p in procs])
        budget = self.opts.startup_timeout + ticks / 20.0 + 30.0
        try:
            finished = _wait_all(procs, tree, launch + budget)
        finally:
            if latency_fd is not None:
                os.close(latency_fd)
        result["wall_s"] = time.monotonic() - launch
        result["leftovers_killed"] = [] if finished else _end(procs, tree)
        result["peak_rss_bytes"] = tree.peak_rss_bytes()
        merged: dict = {}
        for role, path in paths.items():
            if path.exists():
                merged.update(json.loads(path.read_text()).get("roles", {}))
        plant, recorder = merged.get("plant", {}), merged.get("recorder", {})
        for key in ("ticks", "wall_s", "ticks_per_s", "topology_matches_contract", "topology_note"):
            if key in plant:
                result[key if key != "wall_s" else "loop_wall_s"] = plant[key]
        if "first_tick_monotonic" in plant:
            result["startup_to_first_tick_s"] = plant["first_tick_monotonic"] - launch
        result["recorded"], result["missing"] = recorder.get("recorded"), recorder.get("missing")
        result["recorded_bytes"] = recorder.get("bytes")
        failures = [f"{r}: {v['failure']}" for r, v in merged.items() if v.get("failure")]
        if not finished:
            failures.append(f"did not finish within {budget:.0f} s")
        if plant.get("ticks") != ticks:
            failures.append(f"plant ran {plant.get('ticks')} of {ticks} ticks")
        if failures:
            logs = "; ".join(_tail(self.work / f"{name}.{r}.log", 400) for r in roles)
            result["message"] = "; ".join(failures) + (f" | logs: {logs}" if logs.strip() else "")
        else:
            result["status"] = "ok"
        return result


def graph_run_tuning(keep_latency: bool = False):
    """What a default `bringup --real-time` here applies (humanoid_gait.realtime.tune at the
    default priority), so the probes, the delivery floor and the tuned empty pipelines mirror it:
    (the wake-up latency request's fd if `keep_latency` and held, else None, SCHED_FIFO priority or
    0, the tuning dict)."""
    from humanoid_gait import realtime
    from humanoid_gait.bringup import DEFAULT_RT_PRIORITY
    fd, tuning = realtime.tune(DEFAULT_RT_PRIORITY)
    if fd is not None and not keep_latency:
        os.close(fd)
        fd = None
    return fd, tuning["fifo_priority"], tuning


def _fifo_env(env: dict, priority: int) -> dict:
    """A child's environment asking it to take SCHED_FIFO `priority` once set up (as bringup's loop
    nodes do; humanoid_gait.realtime.ENV_PRIORITY); `env` itself for 0."""
    from humanoid_gait.realtime import ENV_PRIORITY
    return dict(env, **{ENV_PRIORITY: str(priority)}) if priority else env


def clock_publisher_main(seconds: float, result_path: str | None) -> int:
    """/clock at 100 Hz for `seconds`, paced as the plant paces its ticks in real time (sleep, then
    spin the last realtime.SPIN_S), once the probe subscribes; then the plant's end report."""
    import rclpy
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import String
    from humanoid_gait.nodes import contract as c
    from humanoid_gait.realtime import wait_until
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node("bench_clock_publisher", start_parameter_services=False, enable_rosout=False,
                             parameter_overrides=[Parameter("start_type_description_service", value=False)])
    clock_pub = node.create_publisher(ClockMsg, "/clock", QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.VOLATILE))
    report_pub = node.create_publisher(String, c.REPORT, QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL))
    limit = time.monotonic() + 60.0
    while clock_pub.get_subscription_count() < 1 and time.monotonic() < limit:
        time.sleep(0.01)
    msg = ClockMsg()
    period_ns = int(round(TICK_PERIOD * NS_PER_S))
    lateness = []
    take_priority_from_env()
    start = time.perf_counter()
    for k in range(int(round(seconds / TICK_PERIOD))):
        due = start + k * TICK_PERIOD
        wait_until(due)
        lateness.append(time.perf_counter() - due)
        msg.clock.sec, msg.clock.nanosec = divmod(k * period_ns, NS_PER_S)
        clock_pub.publish(msg)
    report_pub.publish(String(data=json.dumps({"node": "plant"})))
    if result_path:
        Path(result_path).write_text(json.dumps({"start_lateness_s": _stats(lateness)}))
    time.sleep(1.0)                     # the latched report reaches the probe before this process goes
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


def _probe_figures(probe: dict, launch: float) -> dict:
    """Start-up and jitter from the /clock arrivals [(stamp_ns, monotonic_s)]."""
    out = {}
    arrivals = probe.get("clock") or []
    if not arrivals:
        return {"probe_note": "the probe received no /clock message"}
    period_ns = int(round(TICK_PERIOD * NS_PER_S))
    ticks = np.array([s // period_ns for s, _ in arrivals], dtype=float)
    at = np.array([a for _, a in arrivals], dtype=float)
    first_tick = int(ticks[0])
    out["probe_first_tick_seen"] = first_tick
    out["startup_to_first_tick_s"] = float(at[0] - first_tick * TICK_PERIOD - launch)
    if first_tick:
        out["probe_note"] = (f"the probe missed ticks 0..{first_tick - 1}; start-up extrapolated at "
                             f"{TICK_PERIOD * 1e3:g} ms per tick")
    # tick jitter: |interval between consecutive tick starts - 10 ms|
    consecutive = np.diff(ticks) == 1
    out["jitter_s"] = _stats(np.abs(np.diff(at)[consecutive] - TICK_PERIOD))
    # lag behind the ideal 100 Hz grid (offset: the earliest tick); it only grows when beats are lost
    late = at - ticks * TICK_PERIOD
    late -= late.min()
    out["lag_s"] = _stats(late)
    out["final_lag_s"] = float(late[-1])
    out["probe_ticks"] = int(ticks.size)
    return out


# =============================================================================================
# the empty pipeline (rclpy is imported only in its own processes)
# =============================================================================================
EMPTY_ROLES = ("plant", "phase_selector", "reference_generator", "opc_controller", "computed_torque", "recorder")
STAGE_ROLES = EMPTY_ROLES[:5]
# name, type, publisher, stage subscribers, payload (float64 values or joint vectors), plant step
EMPTY_TOPICS = (
    ("/clock", "clock", "plant", (), 0, "start"),
    ("/plant/pre_switch/phase", "array", "plant", ("phase_selector",), 1, "start"),
    ("/plant/pre_switch/key_points", "array", "plant", ("phase_selector",), 18, "start"),
    ("/gait/phase", "array", "phase_selector",
     ("plant", "reference_generator", "opc_controller", "computed_torque"), 1, None),
    ("/joint_states", "joint_state", "plant", ("opc_controller", "computed_torque"), ("position", "velocity"), "phase"),
    ("/plant/key_points", "array", "plant", ("reference_generator", "opc_controller"), 36, "phase"),
    ("/gait/reference", "array", "reference_generator", ("opc_controller",), 20, None),
    ("/control/command_accel", "array", "opc_controller", ("computed_torque",), 12, None),
    ("/control/torques", "array", "computed_torque", ("plant",), 12, None),
    ("/plant/applied_effort", "joint_state", "plant", (), ("effort",), "torques"),
    ("/plant/joint_accel", "array", "plant", (), 12, "torques"),
    ("/plant/reactions", "array", "plant", (), 36, "torques"),
    ("/plant/loop_error", "array", "plant", (), 1, "torques"),
    ("/plant/ground_wrench/left", "wrench", "plant", (), 0, "torques"),
    ("/plant/ground_wrench/right", "wrench", "plant", (), 0, "torques"),
    ("/plant/ground_cop", "array", "plant", (), 6, "torques"),
) + tuple((f"/plant/joint_wrench/{side}_{joint}", "wrench", "plant", (), 0, "torques")
          for joint in ("hip", "knee", "ankle", "toe") for side in ("left", "right")) + (
    ("/plant/joint_points", "array", "plant", (), 24, "torques"),
)
EMPTY_READY = "/bench_empty/ready"
EMPTY_DONE = "/bench_empty/done"
EMPTY_REPORT = "/bench_empty/report"
DRAIN_TIMEOUT = 10.0


def wrench_feet(tick: int) -> tuple[str, ...]:
    """Feet whose ground wrench the empty plant publishes at `tick`: like a gait with 40 % double
    support (both feet) and single support alternating (one foot)."""
    if tick % 5 < 2:
        return ("left", "right")
    return ("left",) if (tick // 5) % 2 == 0 else ("right",)


def toe_sides(tick: int) -> tuple[str, ...]:
    """The pivoting toe whose joint wrench the empty plant publishes (double-support ticks)."""
    if tick % 5 < 2:
        return ("right",) if (tick // 5) % 2 == 0 else ("left",)
    return ()


def expected_counts(ticks: int) -> dict[str, int]:
    counts = {name: ticks for name, *_ in EMPTY_TOPICS}
    for foot in ("left", "right"):
        counts[f"/plant/ground_wrench/{foot}"] = sum(foot in wrench_feet(k) for k in range(ticks))
        counts[f"/plant/joint_wrench/{foot}_toe"] = sum(foot in toe_sides(k) for k in range(ticks))
    return counts


def _contract_topology() -> tuple[bool | None, str]:
    """Do the empty pipeline's topics equal the graph's contract (names, types, who publishes, who
    subscribes)?"""
    try:
        from humanoid_gait.nodes import contract as c
    except Exception as exc:                    # the contract is another engineer's module
        return None, f"contract not importable: {exc!r}"
    kinds = {"clock": "Clock", "array": "Float64MultiArray", "joint_state": "JointState", "wrench": "WrenchStamped"}
    ours = {(n, kinds[k], p, tuple(sorted(s))) for n, k, p, s, _, _ in EMPTY_TOPICS}
    theirs = {(t.name, t.msg_type.__name__, t.publisher, tuple(sorted(t.subscribers))) for t in c.TOPICS}
    if ours == theirs:
        return True, ""
    return False, f"only in the empty pipeline: {sorted(ours - theirs)}; only in the contract: {sorted(theirs - ours)}"


class EmptyPipeline:
    """The nodes of one empty-pipeline process and their shared end condition."""

    def __init__(self, ticks: int, roles, startup_timeout: float, typed: bool = False):
        import rclpy
        from rclpy.clock import Clock, ClockType
        from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
        self.rclpy = rclpy
        self.ticks = ticks
        self.typed = typed              # stages publish and take rclpy message objects (else CDR bytes)
        self.roles = tuple(roles)
        self.deadline = time.monotonic() + startup_timeout + ticks / 20.0 + 20.0
        self.steady = lambda: Clock(clock_type=ClockType.STEADY_TIME)
        self.data_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000,
                                   reliability=ReliabilityPolicy.RELIABLE, durability=DurabilityPolicy.VOLATILE)
        self.latched_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10,
                                      reliability=ReliabilityPolicy.RELIABLE,
                                      durability=DurabilityPolicy.TRANSIENT_LOCAL)
        self.done = rclpy.task.Future()
        self.results: dict[str, dict] = {}
        self.nodes = [EmptyNode(role, self) for role in reversed(self.roles)]

    def finish(self, role: str, **result) -> None:
        self.results.setdefault(role, {}).update(result)
        self.results[role]["finished"] = True
        if all(self.results.get(r, {}).get("finished") for r in self.roles) and not self.done.done():
            self.done.set_result(True)

    def watchdog(self) -> None:
        if time.monotonic() > self.deadline and not self.done.done():
            for node in self.nodes:
                if not self.results.get(node.role, {}).get("finished"):
                    self.results.setdefault(node.role, {})["failure"] = (
                        f"deadline passed before the run ended ({node.state()})")
            self.done.set_result(False)


class EmptyNode:
    """One node of the empty pipeline: the graph's topics for its role, the same lockstep rule (act on
    tick k once every input of tick k is in), no computation: outputs are pre-built messages whose
    header (tick, t) is overwritten."""

    def __init__(self, role: str, pipe: EmptyPipeline):
        from rclpy.parameter import Parameter
        from std_msgs.msg import String
        self.role, self.pipe = role, pipe
        self.String = String
        self.node = pipe.rclpy.create_node(
            f"empty_{role}", start_parameter_services=False, enable_rosout=False,
            parameter_overrides=[Parameter("use_sim_time", value=role != "plant"),
                                 Parameter("start_type_description_service", value=False)])
        self.period_ns = int(round(TICK_PERIOD * NS_PER_S))
        self.links: list = []
        self.pubs: dict[str, tuple] = {}
        self.ready_pub = self.node.create_publisher(String, EMPTY_READY, pipe.latched_qos)
        self.node.create_timer(1.0, pipe.watchdog, clock=pipe.steady())
        if role == "recorder":
            self._setup_recorder()
        else:
            self._setup_stage()
        self.node.create_subscription(String, EMPTY_REPORT, self._on_report, pipe.latched_qos)
        self.link_timer = self.node.create_timer(0.02, self._check_links, clock=pipe.steady())

    # --- messages -----------------------------------------------------------------------------
    # The stages of the graph publish serialized CDR and read their inputs from raw subscriptions
    # (humanoid_gait.nodes.cdr), so the floor does the same: each topic's message is serialized once
    # by rclpy at set-up, and a tick only patches its tick number into the bytes (float64 data[0] of
    # an array, the header stamp otherwise) and reads it back. The typed kind (--empty-typed) patches
    # the tick into one message object per topic and lets rclpy serialise and deserialise it.
    def _message(self, kind: str, payload):
        """(template, where the tick sits): the message object (typed) or its CDR bytes and the byte
        offset of its tick (float64 data[0] of an array, the header stamp otherwise)."""
        msg = self._template(kind, payload)
        if self.pipe.typed:
            return msg, None
        from rclpy.serialization import serialize_message
        data = serialize_message(msg)
        if kind == "array":
            return data, len(data) - 8 * (2 + payload)          # where data[0] sits
        return data, 4                                           # the stamp after the encapsulation

    @staticmethod
    def _template(kind: str, payload):
        """The message object a typed stage publishes (its tick patched in per tick)."""
        if kind == "array":
            from std_msgs.msg import Float64MultiArray, MultiArrayDimension
            msg = Float64MultiArray()
            msg.layout.dim = [MultiArrayDimension(label=",".join(f"v{i}" for i in range(payload)),
                                                  size=payload, stride=payload)]
            msg.layout.data_offset = 2
            msg.data = array.array("d", bytes(8 * (2 + payload)))
            return msg
        if kind == "joint_state":
            from sensor_msgs.msg import JointState
            msg = JointState()
            msg.name = [f"theta{k}" for k in range(2, 14)]
            for field in payload:
                setattr(msg, field, array.array("d", bytes(8 * 12)))
            return msg
        if kind == "wrench":
            from geometry_msgs.msg import WrenchStamped
            return WrenchStamped()
        from rosgraph_msgs.msg import Clock as ClockMsg
        return ClockMsg()

    def _stamp_typed(self, kind: str, msg, tick: int):
        if kind == "array":
            msg.data[0] = float(tick)
            msg.data[1] = tick * TICK_PERIOD
            return msg
        stamp = msg.clock if kind == "clock" else msg.header.stamp
        stamp.sec, stamp.nanosec = divmod(tick * self.period_ns, NS_PER_S)
        return msg

    def _tick_typed(self, kind: str, msg) -> int:
        if kind == "array":
            return int(msg.data[0])
        stamp = msg.clock if kind == "clock" else msg.header.stamp
        return (stamp.sec * NS_PER_S + stamp.nanosec) // self.period_ns

    _F64X2 = struct.Struct("<dd")
    _STAMP = struct.Struct("<iI")

    def _stamp(self, kind: str, template, tick: int) -> bytes:
        data, at = template
        if kind == "array":
            return b"".join((data[:at], self._F64X2.pack(float(tick), tick * TICK_PERIOD), data[at + 16:]))
        return b"".join((data[:at], self._STAMP.pack(*divmod(tick * self.period_ns, NS_PER_S)), data[at + 8:]))

    def _tick_of(self, kind: str, data, at: int = 4) -> int:
        if self.pipe.typed:
            return self._tick_typed(kind, data)
        if kind == "array":
            return int(struct.unpack_from("<d", data, at)[0])
        sec, nanosec = self._STAMP.unpack_from(data, 4)
        return (sec * NS_PER_S + nanosec) // self.period_ns

    def _publish(self, topic: str, tick: int) -> None:
        pub, kind, template = self.pubs[topic]
        if self.pipe.typed:
            pub.publish(self._stamp_typed(kind, template[0], tick))
        else:
            pub.publish(self._stamp(kind, template, tick))

    # --- wiring ---------------------------------------------------------------------------------
    def _setup_stage(self) -> None:
        node, qos = self.node, self.pipe.data_qos
        self.inputs = [name for name, _, _, subscribers, _, _ in EMPTY_TOPICS if self.role in subscribers]
        self.array_at: dict[str, int] = {}          # topic -> byte offset of its tick
        for name, kind, publisher, subscribers, payload, step in EMPTY_TOPICS:
            if publisher == self.role:
                pub = node.create_publisher(self._type(kind), name, qos)
                self.pubs[name] = (pub, kind, self._message(kind, payload))
                if subscribers:
                    wanted = len(subscribers) + 1          # + the recorder
                    self.links.append((f"{name} -> {wanted} subscribers",
                                       lambda pub=pub, wanted=wanted: pub.get_subscription_count() >= wanted))
            if self.role in subscribers:
                self.array_at[name] = self._message(kind, payload)[1]      # where the tick sits
                sub = node.create_subscription(self._type(kind), name, self._on_input(name, kind), qos,
                                               raw=not self.pipe.typed)
                self.links.append((f"{name} <- publisher", lambda sub=sub: sub.get_publisher_count() >= 1))
        self.outputs = {step: [n for n, _, p, _, _, s in EMPTY_TOPICS if p == self.role and s == step]
                        for step in ("start", "phase", "torques", None)}
        self.pending: dict[int, int] = {}
        self.tick = 0
        if self.role == "plant":
            self.waiting_for = set(EMPTY_ROLES) - {"plant"}
            node.create_subscription(self.String, EMPTY_READY, self._on_ready, self.pipe.latched_qos)
            self.done_pub = node.create_publisher(self.String, EMPTY_DONE, self.pipe.latched_qos)
            self.links_ok = False
            self.started = False
            contract_ok, note = _contract_topology()
            self.pipe.results.setdefault("plant", {}).update(topology_matches_contract=contract_ok,
                                                             topology_note=note)

    @staticmethod
    def _type(kind: str):
        if kind == "array":
            from std_msgs.msg import Float64MultiArray
            return Float64MultiArray
        if kind == "joint_state":
            from sensor_msgs.msg import JointState
            return JointState
        if kind == "wrench":
            from geometry_msgs.msg import WrenchStamped
            return WrenchStamped
        from rosgraph_msgs.msg import Clock as ClockMsg
        return ClockMsg

    def _setup_recorder(self) -> None:
        self.counts = dict.fromkeys((n for n, *_ in EMPTY_TOPICS), 0)
        self.bytes = 0
        self.expected = expected_counts(self.pipe.ticks)
        self.drain_timer = None
        for name, kind, *_ in EMPTY_TOPICS:
            sub = self.node.create_subscription(self._type(kind), name, self._on_raw(name), self.pipe.data_qos,
                                                raw=True)
            self.links.append((f"{name} <- publisher", lambda sub=sub: sub.get_publisher_count() >= 1))
        self.node.create_subscription(self.String, EMPTY_DONE, self._on_done, self.pipe.latched_qos)
        self.report_pub = self.node.create_publisher(self.String, EMPTY_REPORT, self.pipe.latched_qos)

    def _check_links(self) -> None:
        if self.link_timer is None or self.missing_links():
            return
        self.node.destroy_timer(self.link_timer)
        self.link_timer = None
        self.ready_pub.publish(self.String(data=json.dumps({"role": self.role, "pid": os.getpid()})))
        if self.role == "plant":
            self.links_ok = True
            self._maybe_start()

    def missing_links(self) -> list[str]:
        return [label for label, matched in self.links if not matched()]

    def state(self) -> str:
        """What this node still waits for (for a failure message)."""
        if self.link_timer is not None:
            return f"links not matched: {self.missing_links()}"
        if self.role == "plant" and not self.started:
            return f"waiting for ready from {sorted(self.waiting_for)}"
        if self.role == "recorder":
            return "recording"
        if self.role == "plant":
            return f"at tick {self.tick}"
        return f"inputs pending {dict(list(self.pending.items())[:4])} of {len(self.inputs)}"

    # --- the lockstep -------------------------------------------------------------------------
    def _on_ready(self, msg) -> None:
        self.waiting_for.discard(json.loads(msg.data).get("role"))
        self._maybe_start()

    def _maybe_start(self) -> None:
        if self.started or self.waiting_for or not self.links_ok:
            return
        self.started = True
        self.first_tick_monotonic = time.monotonic()
        self.wall_start = time.perf_counter()
        self._start_tick()

    def _start_tick(self) -> None:
        for topic in self.outputs["start"]:
            self._publish(topic, self.tick)

    def _on_input(self, name: str, kind: str):
        at = self.array_at[name]
        if self.role == "plant":
            if name == "/gait/phase":
                def on_phase(msg) -> None:
                    tick = self._tick_of(kind, msg, at)
                    for topic in self.outputs["phase"]:
                        self._publish(topic, tick)
                return on_phase

            def on_torques(msg) -> None:
                tick = self._tick_of(kind, msg, at)
                for topic in self.outputs["torques"]:
                    if topic.startswith("/plant/ground_wrench/") and topic.rsplit("/", 1)[1] not in wrench_feet(tick):
                        continue
                    if topic.endswith("_toe") and topic.rsplit("/", 1)[1][:-4] not in toe_sides(tick):
                        continue
                    self._publish(topic, tick)
                self.tick = tick + 1
                if self.tick < self.pipe.ticks:
                    self._start_tick()
                else:
                    self._end_run()
            return on_torques
        needed = len(self.inputs)

        def on_input(msg) -> None:
            tick = self._tick_of(kind, msg, at)
            got = self.pending.get(tick, 0) + 1
            if got < needed:
                self.pending[tick] = got
                return
            self.pending.pop(tick, None)
            for topic in self.outputs[None]:
                self._publish(topic, tick)
        return on_input

    def _end_run(self) -> None:
        wall = time.perf_counter() - self.wall_start
        body = {"ticks": self.tick, "wall_s": wall, "ticks_per_s": self.tick / wall if wall > 0 else None,
                "first_tick_monotonic": self.first_tick_monotonic}
        self.pipe.results.setdefault("plant", {}).update(body)
        self.done_pub.publish(self.String(data=json.dumps(body)))

    # --- recorder ----------------------------------------------------------------------------
    def _on_raw(self, name: str):
        counts = self.counts

        def on_message(data: bytes) -> None:
            counts[name] += 1
            self.bytes += len(data)
        return on_message

    def _on_done(self, _msg) -> None:
        if self.drain_timer is None:
            self.drain_until = time.monotonic() + DRAIN_TIMEOUT
            self.drain_timer = self.node.create_timer(0.02, self._drain, clock=self.pipe.steady())
            self._drain()

    def _drain(self) -> None:
        missing = {t: n - self.counts[t] for t, n in self.expected.items() if self.counts[t] < n}
        if missing and time.monotonic() < self.drain_until:
            return
        if self.drain_timer is not None:
            self.node.destroy_timer(self.drain_timer)
        body = {"recorded": dict(self.counts), "bytes": self.bytes, "missing": missing}
        self.pipe.results.setdefault("recorder", {}).update(body)
        self.report_pub.publish(self.String(data=json.dumps(body)))

    def _on_report(self, _msg) -> None:
        self.pipe.finish(self.role)


def _make_executor(kind: str):
    """The graph's choice (humanoid_gait.nodes.base.make_executor): EventsExecutor unless
    HUMANOID_GAIT_EXECUTOR says 'single'."""
    if kind == "events":
        try:
            from rclpy.experimental import EventsExecutor
            return EventsExecutor()
        except ImportError:
            pass
    from rclpy.executors import SingleThreadedExecutor
    return SingleThreadedExecutor()


def recorder_nice() -> int:
    """The niceness bringup gives the recorder's process (its `nice` in config/nodes.yaml)."""
    from .bringup import config_dir, read_parameter_file
    return int(read_parameter_file(config_dir() / "nodes.yaml", "recorder").get("nice", 0))


def empty_node_main(role: str, ticks: int, result_path: str | None, startup_timeout: float,
                    typed: bool = False) -> int:
    import rclpy
    from rclpy.signals import SignalHandlerOptions
    roles = EMPTY_ROLES if role == "all" else (role,)
    if any(r not in EMPTY_ROLES for r in roles):
        print(f"unknown role {role!r}; expected one of {EMPTY_ROLES} or 'all'", file=sys.stderr)
        return 2
    if role == "recorder":
        os.nice(recorder_nice())           # as the graph's recorder process (config/nodes.yaml)
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    pipe = EmptyPipeline(ticks, roles, startup_timeout, typed)
    executor = _make_executor(os.environ.get("HUMANOID_GAIT_EXECUTOR", "events"))
    for n in pipe.nodes:
        executor.add_node(n.node)
    take_priority_from_env()
    try:
        # a finite timeout: this rclpy's EventsExecutor fires no timers in spin() or in
        # spin_until_future_complete() without one
        while not pipe.done.done():
            executor.spin_until_future_complete(pipe.done, timeout_sec=1.0)
    except KeyboardInterrupt:
        for r in roles:
            pipe.results.setdefault(r, {}).setdefault("failure", "interrupted")
    if result_path:
        Path(result_path).write_text(json.dumps({"pid": os.getpid(), "roles": _clean(pipe.results)}))
    for n in pipe.nodes:
        executor.remove_node(n.node)
        n.node.destroy_node()
    executor.shutdown()
    rclpy.try_shutdown()
    return 0


# =============================================================================================
# the /clock probe (its own process in the graph's domain)
# =============================================================================================
def clock_probe_main(path: str, timeout: float) -> int:
    """Record (stamp, arrival) of every /clock message and the graph's ready/report handshake until
    the plant reports (or `timeout` s), then write them to `path`."""
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
    from rclpy.signals import SignalHandlerOptions
    from rosgraph_msgs.msg import Clock as ClockMsg
    from std_msgs.msg import String
    try:
        from humanoid_gait.nodes import contract as c
        ready_topic, report_topic = c.READY, c.REPORT
    except Exception:
        ready_topic, report_topic = "/humanoid_gait/ready", "/humanoid_gait/report"
    rclpy.init(signal_handler_options=SignalHandlerOptions.NO)
    node = rclpy.create_node(f"bench_clock_probe_{os.getpid()}", start_parameter_services=False, enable_rosout=False,
                             parameter_overrides=[Parameter("start_type_description_service", value=False)])
    data_qos = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                          durability=DurabilityPolicy.VOLATILE)
    latched = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    clock_rx, ready, state = [], {}, {"plant_report": None}

    def on_clock(msg) -> None:
        clock_rx.append((msg.clock.sec * NS_PER_S + msg.clock.nanosec, time.monotonic()))

    def on_ready(msg) -> None:
        body = json.loads(msg.data)
        ready.setdefault(body.get("node", "?"), {"monotonic": time.monotonic(), "pid": body.get("pid")})

    def on_report(msg) -> None:
        if json.loads(msg.data).get("node") == "plant" and state["plant_report"] is None:
            state["plant_report"] = time.monotonic()

    node.create_subscription(ClockMsg, "/clock", on_clock, data_qos)
    node.create_subscription(String, ready_topic, on_ready, latched)
    node.create_subscription(String, report_topic, on_report, latched)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    take_priority_from_env()
    print("probe ready", flush=True)
    limit = time.monotonic() + timeout
    try:
        while state["plant_report"] is None and time.monotonic() < limit:
            executor.spin_once(timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    Path(path).write_text(json.dumps({"clock": clock_rx, "ready": ready, **state}))
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


# =============================================================================================
# the table
# =============================================================================================
def _verdict(value, target, better: str) -> str:
    if not _finite(value):
        return "—"
    if better == "low":
        return "PASS" if value <= target else "MISS"
    if better == "lt":
        return "PASS" if value < target else "MISS"
    return "PASS" if value >= target else "MISS"


class Table:
    def __init__(self):
        self.rows: list[dict] = []

    def add(self, section, figure, value, shown, target_text="", target=None, better="low", unit=""):
        verdict = _verdict(value, target, better) if target is not None else ""
        self.rows.append({"section": section, "figure": figure, "value": value, "unit": unit, "shown": shown,
                          "target": target_text, "target_value": target, "verdict": verdict})

    def note(self, section, text):
        self.rows.append({"section": section, "figure": text, "value": None, "unit": "", "shown": "",
                          "target": "", "target_value": None, "verdict": "", "note": True})

    def render(self) -> str:
        w_fig = max([len(r["figure"]) for r in self.rows if not r.get("note")] + [20])
        w_val = max([len(r["shown"]) for r in self.rows] + [10])
        w_tgt = max([len(r["target"]) for r in self.rows] + [8])
        lines, section = [], None
        for r in self.rows:
            if r["section"] != section:
                section = r["section"]
                lines.append(f"\n== {section} ==")
            if r.get("note"):
                lines.append(f"   note: {r['figure']}")
            else:
                lines.append(f"   {r['figure']:<{w_fig}}  {r['shown']:>{w_val}}  {r['target']:<{w_tgt}}  "
                             f"{r['verdict']}")
        return "\n".join(lines)


def build_table(res: dict) -> Table:
    t = Table()
    m = res["machine"]
    t.note("machine", f"{m['cpu_model']}, {m['usable_cpus']}/{m['logical_cpus']} CPUs, Python {m['python']}, "
                      f"numpy {m['numpy']}, pinocchio {m.get('pinocchio', '—')}, rclpy {m.get('rclpy', '—')}, "
                      f"load {', '.join(f'{x:.2f}' for x in m.get('load_average_at_start') or [])}"
                      + (f", CPU idle at start {100 * m['cpu_idle_at_start']:.0f} %"
                         if m.get("cpu_idle_at_start") is not None else "")
                      + (f", git {m['git_commit']}" if m.get("git_commit") else ""))
    core = res.get("core")
    if core:
        sec = "1. core tick (in-process runner)"
        if core.get("status") != "ok":
            t.note(sec, f"run {core.get('status')}: {core.get('message')}")
        t.note(sec, f"{core['ticks']} ticks, {core['cycles']} gait cycles, {core['sim_s']:.2f} s simulated, "
                    f"integrator {core['integrator']} x{core['substeps']}")
        if core.get("passes", 1) > 1:
            each = ", ".join(f"{r:.1f}x" for r in core["pass_real_time_factors"] if r)
            t.note(sec, f"each tick's best of {core['passes']} passes"
                        f"{'' if core.get('per_tick_best_of_passes') else ' (passes differ: first pass only)'}; "
                        f"real-time factor of each pass on its own: {each}")
        for kind in ("SS", "DS"):
            s = core["tick_s"][kind]
            t.add(sec, f"tick {kind} median (n={s['n']})", s["median"], _ms(s["median"]), "≤ 0.200 ms",
                  TARGET_CORE_TICK_S, unit="s")
            t.add(sec, f"tick {kind} p95", s["p95"], _ms(s["p95"]), "≤ 0.200 ms", TARGET_CORE_TICK_S, unit="s")
        s = core["tick_s"]["switch"]
        if s["n"]:
            t.add(sec, f"tick with phase switch, median (n={s['n']})", s["median"], _ms(s["median"]), unit="s")
        rtf = core["real_time_factor"]
        t.add(sec, "real-time factor", rtf, f"{rtf:.2f} x", "≥ 50 x", TARGET_CORE_RTF, better="high")
        split = ", ".join(f"{k} {1e3 * v:.3f}" for k, v in core["stage_mean_s"].items() if v is not None)
        t.note(sec, f"mean ms per tick by stage: {split}")
    pino = res.get("pinocchio")
    if pino:
        sec = "2. plant direct dynamics vs Pinocchio (same states)"
        if pino.get("status") != "ok":
            t.note(sec, f"skipped: {pino.get('message')}")
        else:
            for kind in ("SS", "DS"):
                p = pino[kind]
                t.add(sec, f"{kind} ours median (n={p['ours_s']['n']})", p["ours_s"]["median"],
                      _ms(p["ours_s"]["median"]), unit="s")
                t.add(sec, f"{kind} Pinocchio median", p["pinocchio_s"]["median"], _ms(p["pinocchio_s"]["median"]),
                      unit="s")
                r = p["ratio_median"]
                t.add(sec, f"{kind} ratio ours/Pinocchio", r, f"{r:.1f} x" if _finite(r) else "—", "≤ 10 x",
                      TARGET_PINOCCHIO_RATIO)
                g = p.get("ours_general_s")
                if g:
                    t.add(sec, f"{kind} ours, general functions (reference path)", g["median"], _ms(g["median"]),
                          unit="s")
            kkt = pino["DS"].get("pinocchio_kkt_s")
            if kkt:
                t.add(sec, "DS Pinocchio KKT in numpy (test reference), median", kkt["median"], _ms(kkt["median"]),
                      unit="s")
                r = pino["DS"]["ratio_median_kkt"]
                t.add(sec, "DS ratio ours/Pinocchio KKT", r, f"{r:.1f} x", unit="")
            t.note(sec, f"Pinocchio: SS {pino['SS'].get('pinocchio_method')}, DS {pino['DS'].get('pinocchio_method')}")
            t.note(sec, f"agreement: max rel. q̈ difference SS {pino['SS']['max_rel_diff_qdd']:.1e}, "
                        f"DS {pino['DS']['max_rel_diff_qdd']:.1e} (KKT {pino['DS'].get('max_rel_diff_qdd_kkt', 0):.1e})")
    ros = res.get("ros")
    if ros:
        sec = "3. ROS graph, lockstep (ticks/s)"
        if ros.get("status") == "skipped":
            t.note(sec, f"skipped: {ros.get('message')}")
        else:
            t.note(sec, f"executor {ros.get('executor')}, {ros.get('sim_s'):g} s simulated per run, "
                        f"best of {ros.get('repeats')} run(s), "
                        + ("with the visualizer" if ros.get("visualizer") else "without the visualizer (--no-viz)"))
            for mode in ("processes", "composed"):
                g, e = ros["graph"].get(mode, {}), ros["empty"].get(mode, {})
                t.add(sec, f"graph, {mode}" + (" (recorder on)" if mode == "processes" else ""),
                      g.get("ticks_per_s"), _tps(g.get("ticks_per_s")), unit="1/s")
                t.add(sec, f"empty pipeline, {mode}, serialized CDR", e.get("ticks_per_s"), _tps(e.get("ticks_per_s")),
                      unit="1/s")
                et = (ros.get("empty_typed") or {}).get(mode, {})
                t.add(sec, f"empty pipeline, {mode}, message objects", et.get("ticks_per_s"),
                      _tps(et.get("ticks_per_s")), unit="1/s")
                r = ros["ratio"].get(mode)
                t.add(sec, f"{mode}: tick time ours/empty (CDR floor)", r, f"{r:.2f} x" if _finite(r) else "—",
                      "≤ 1.5 x", TARGET_LOCKSTEP_RATIO)
                r = (ros.get("ratio_typed") or {}).get(mode)
                t.add(sec, f"{mode}: tick time ours/empty (message-object floor)", r,
                      f"{r:.2f} x" if _finite(r) else "—", "≤ 1.5 x", TARGET_LOCKSTEP_RATIO)
            tuned = ros.get("tuned")
            if tuned:
                t.note(sec, "tuned: as bringup --rt-tuning (" + describe_tuning(tuned.get("rt_tuning"))
                       + "), the empty pipelines likewise")
                for mode in ("processes", "composed"):
                    g, e, et = (tuned[k].get(mode, {}) for k in ("graph", "empty", "empty_typed"))
                    t.add(sec, f"tuned, {mode}: graph; empty CDR / objects", g.get("ticks_per_s"),
                          f"{_tps(g.get('ticks_per_s'))}; {_tps(e.get('ticks_per_s'))} / {_tps(et.get('ticks_per_s'))}",
                          unit="1/s")
                    for key, floor in (("ratio", "CDR floor"), ("ratio_typed", "message-object floor")):
                        r = tuned[key].get(mode)
                        t.add(sec, f"tuned, {mode}: tick time ours/empty ({floor})", r,
                              f"{r:.2f} x" if _finite(r) else "—", "≤ 1.5 x", TARGET_LOCKSTEP_RATIO)
            v = ros.get("graph_with_visualizer_ticks_per_s")
            if v is not None:
                t.add(sec, "graph as bringup's default (+ visualizer), processes", v, _tps(v), unit="1/s")
            for mode in ("processes", "composed"):
                g, e = ros["graph"].get(mode, {}), ros["empty"].get(mode, {})
                if len(g.get("all_ticks_per_s", [])) > 1 or len(e.get("all_ticks_per_s", [])) > 1:
                    et = (ros.get("empty_typed") or {}).get(mode, {})
                    t.note(sec, f"{mode}, every run: graph {_tps_list(g.get('all_ticks_per_s'))}, "
                                f"empty CDR {_tps_list(e.get('all_ticks_per_s'))}, "
                                f"empty objects {_tps_list(et.get('all_ticks_per_s'))}")
            for msg in ros.get("problems", []):
                t.note(sec, msg)
    for key, title in (("realtime", "4. real-time mode (100 Hz)"),
                       ("realtime_composed", "4b. real-time mode (100 Hz), --composed")):
        _realtime_rows(t, res.get(key), title)
    floor = res.get("realtime_delivery_floor")
    if floor:
        sec = "4c. real-time delivery floor: one /clock publisher at 100 Hz and the probe, nothing else"
        t.note(sec, "real-time tuning as the graph's runs: " + describe_tuning(floor.get("rt_tuning")))
        if floor.get("status") != "ok":
            t.note(sec, f"run {floor.get('status')}: {floor.get('message')}")
        else:
            j = floor.get("jitter_s") or {}
            t.add(sec, "jitter at the probe p50 / p99 / max", j.get("p99"),
                  f"{_ms(j.get('median'))} / {_ms(j.get('p99'))} / {_ms(j.get('max'))}", unit="s")
            late = floor.get("start_lateness_s") or {}
            t.add(sec, "publisher's own lateness p50 / p99 / max", late.get("p99"),
                  f"{_ms(late.get('median'))} / {_ms(late.get('p99'))} / {_ms(late.get('max'))}", unit="s")
            t.note(sec, "what this machine and rclpy give a subscriber of a 100 Hz topic with nothing else "
                        "running (its own run: the VM's noise moves it from run to run; an idle vCPU also "
                        "wakes more slowly than a busy one)")
    fp = res.get("footprint")
    if fp:
        sec = "5. footprint"
        for name, b in sorted((fp.get("peak_rss_bytes") or {}).items()):
            t.add(sec, f"peak RSS {name}", b, f"{b / 1e6:.1f} MB", "< 150 MB", TARGET_NODE_RSS_B, better="lt", unit="B")
        for name, b in sorted((fp.get("composed_peak_rss_bytes") or {}).items()):
            t.add(sec, f"peak RSS composed: {name}", b, f"{b / 1e6:.1f} MB", unit="B")
        b = fp.get("empty_node_peak_rss_bytes")
        if b:
            t.add(sec, "peak RSS of an empty-pipeline node (rclpy floor)", b, f"{b / 1e6:.1f} MB", unit="B")
        b = fp.get("bag_bytes_per_sim_s")
        t.add(sec, "bag per simulated second", b, "—" if b is None else f"{b / 1e6:.3f} MB", "≤ 1 MB",
              TARGET_BAG_B_PER_SIM_S, unit="B/s")
        s = fp.get("startup_to_first_tick_s")
        t.add(sec, "bringup start-up to first tick", s, "—" if s is None else f"{s:.2f} s", unit="s")
        s = fp.get("processes_ready_after_s")
        if s is not None:
            t.add(sec, "bringup (processes): all nodes ready after", s, f"{s:.2f} s", unit="s")
        s = fp.get("composed_startup_ready_s")
        if s is not None:
            t.add(sec, "bringup --composed: all nodes ready after", s, f"{s:.2f} s", unit="s")
        for msg in fp.get("notes", []):
            t.note(sec, msg)
    return t


def _realtime_rows(t: Table, rt: dict | None, sec: str) -> None:
    if not rt:
        return
    if rt.get("status") == "skipped":
        t.note(sec, f"skipped: {rt.get('message')}")
    else:
        t.note(sec, f"{rt.get('sim_s_requested'):g} s at 100 Hz, {rt.get('mode')}, executor {rt.get('executor')}, "
                    + ("with" if rt.get("visualizer") else "without") + " the visualizer"
                    + ("" if rt.get("status") == "ok" else f"; run {rt.get('status')}: {rt.get('message')}"))
        misses = rt.get("deadline_misses")
        t.add(sec, f"missed deadlines (of {rt.get('ticks')} ticks)", misses,
              "—" if misses is None else str(misses), "= 0", TARGET_RT_MISSES)
        j = rt.get("jitter_s") or {}
        t.add(sec, "tick jitter p50", j.get("median"), _ms(j.get("median")), unit="s")
        t.add(sec, "tick jitter p99", j.get("p99"), _ms(j.get("p99")), "< 1 ms", TARGET_RT_P99_JITTER_S,
              better="lt", unit="s")
        t.add(sec, "tick jitter max", j.get("max"), _ms(j.get("max")), unit="s")
        lj = rt.get("loop_priority_jitter_s")
        if lj:
            t.add(sec, "same, probe at the loop's own priority: p50 / p99 / max", lj.get("p99"),
                  f"{_ms(lj.get('median'))} / {_ms(lj.get('p99'))} / {_ms(lj.get('max'))}", "< 1 ms",
                  TARGET_RT_P99_JITTER_S, better="lt", unit="s")
        lag = rt.get("final_lag_s")
        t.add(sec, "lag behind the 100 Hz grid at the end", lag, _ms(lag), unit="s")
        rate = rt.get("ticks_per_s")
        t.add(sec, "achieved tick rate", rate, _tps(rate), unit="1/s")
        first = rt.get("first_tick_s")
        if first is not None:
            t.add(sec, "first tick (one-time set-up; the schedule starts after it)", first, _ms(first), unit="s")
        late = rt.get("start_lateness_s") or {}
        if late:
            t.add(sec, "tick start at the plant, lateness p50 / p99 / max", late.get("p99"),
                  f"{_ms(late.get('median'))} / {_ms(late.get('p99'))} / {_ms(late.get('max'))}", "< 1 ms",
                  TARGET_RT_P99_JITTER_S, better="lt", unit="s")
        t.note(sec, "tick jitter = |interval between consecutive tick starts - 10 ms|, from the arrival of "
                    "/clock at a subscriber in its own process (so it includes delivery); the plant's own "
                    "start lateness is how late it began each tick against its 100 Hz schedule")
        t.note(sec, "real-time tuning: " + describe_tuning(rt.get("rt_tuning"))
               + "; the probe: " + describe_tuning(rt.get("probe_rt_tuning"), fifo_only=True))


def _tps_list(values) -> str:
    return "[" + ", ".join(f"{v:.0f}" for v in values or []) + "] /s"


def _tps(x) -> str:
    return "—" if not _finite(x) else f"{x:.0f} /s"


# =============================================================================================
# main
# =============================================================================================
def add_arguments(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--quick", action="store_true",
                        help="CI smoke mode: 1 gait cycle, 1 s lockstep runs, 3 s real time, 1 repeat")
    parser.add_argument("--output", "-o", default=None, help="JSON file (default bench-<time>.json here)")
    parser.add_argument("--sections", default=",".join(SECTIONS),
                        help=f"comma-separated subset of {','.join(SECTIONS)} (default all; "
                             "footprint comes with ros/realtime)")
    parser.add_argument("--cycles", type=int, default=None, help="core gait cycles (default 10, quick 1)")
    parser.add_argument("--ros-seconds", type=float, default=None,
                        help="simulated s per lockstep run (default 10, quick 1)")
    parser.add_argument("--rt-seconds", type=float, default=None, help="real-time run length, s (default 60, quick 3)")
    parser.add_argument("--rt-composed", action=argparse.BooleanOptionalAction, default=None,
                        help="also run the real-time mode with --composed (default: yes, quick: no)")
    parser.add_argument("--repeats", type=int, default=None,
                        help="lockstep runs per set-up, the best kept (default 2, quick 1)")
    parser.add_argument("--core-passes", type=int, default=None,
                        help="passes of the in-process run; each tick's fastest is kept (default 3, quick 1)")
    parser.add_argument("--executor", choices=("events", "single"), default=None,
                        help="rclpy executor of the graph and the empty pipeline (default: $HUMANOID_GAIT_EXECUTOR "
                             "or events, as the nodes choose)")
    parser.add_argument("--startup-timeout", type=float, default=None, help="wall s for a graph to come up")
    parser.add_argument("--viz", action="store_true",
                        help="keep the visualizer node in the lockstep and real-time runs (default: --no-viz, the "
                             "six nodes the empty pipeline mirrors; one extra run measures the default graph)")
    parser.add_argument("--walker-config", default=None, help="core config file (default config/walker.yaml)")
    parser.add_argument("--profile", type=int, nargs="?", const=2, default=None, metavar="CYCLES",
                        help="also cProfile the core for CYCLES gait cycles (default 2) and print the hot spots")
    parser.add_argument("--work-dir", default=None, help="bags and logs (default: a temporary directory)")
    parser.add_argument("--keep", action="store_true", help="keep the work directory")
    # internal: the processes the bench starts
    parser.add_argument("--empty-node", default=None, metavar="ROLE", help=argparse.SUPPRESS)
    parser.add_argument("--empty-ticks", type=int, default=100, help=argparse.SUPPRESS)
    parser.add_argument("--empty-typed", action="store_true", help=argparse.SUPPRESS)
    parser.add_argument("--result", default=None, help=argparse.SUPPRESS)
    parser.add_argument("--clock-probe", default=None, metavar="JSON", help=argparse.SUPPRESS)
    parser.add_argument("--clock-publisher", type=float, default=None, metavar="SECONDS", help=argparse.SUPPRESS)
    parser.add_argument("--probe-timeout", type=float, default=120.0, help=argparse.SUPPRESS)
    return parser


def build_parser() -> argparse.ArgumentParser:
    return add_arguments(argparse.ArgumentParser(
        prog="humanoid-gait bench", description=__doc__.split("\n\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter))


def _resolve(opts) -> None:
    i = 1 if opts.quick else 0
    for key, values in DEFAULTS.items():
        if getattr(opts, key) is None:
            setattr(opts, key, values[i])
    if opts.executor is None:
        opts.executor = os.environ.get("HUMANOID_GAIT_EXECUTOR", "events")


def run(opts) -> int:
    """The benchmark for parsed options (the `humanoid-gait bench` subcommand)."""
    if opts.empty_node:
        return empty_node_main(opts.empty_node, opts.empty_ticks, opts.result, opts.startup_timeout or 60.0,
                               opts.empty_typed)
    if opts.clock_probe:
        return clock_probe_main(opts.clock_probe, opts.probe_timeout)
    if opts.clock_publisher is not None:
        return clock_publisher_main(opts.clock_publisher, opts.result)
    _resolve(opts)
    sections = [s.strip() for s in opts.sections.split(",") if s.strip()]
    unknown = [s for s in sections if s not in SECTIONS + ("footprint",)]
    if unknown:
        print(f"bench: unknown section(s) {unknown}; expected {SECTIONS}", file=sys.stderr)
        return 2
    output = Path(opts.output or time.strftime("bench-%Y%m%d-%H%M%S.json"))
    from .config import load_config
    cfg = load_config(opts.walker_config)
    res: dict = {"schema": SCHEMA, "created": datetime.datetime.now(datetime.timezone.utc).isoformat(),
                 "quick": opts.quick, "sections": sections, "machine": machine_info(),
                 "settings": {k: getattr(opts, k) for k in ("cycles", "ros_seconds", "rt_seconds", "repeats", "core_passes",
                                                              "executor", "startup_timeout", "viz",
                                                              "rt_composed")}}
    wall0 = time.perf_counter()
    states: list = []
    if "core" in sections or "pinocchio" in sections:
        _say(f"core: {opts.cycles} gait cycle(s) in-process")
        res["core"], states = run_core(cfg, opts.cycles, passes=opts.core_passes)
    if "pinocchio" in sections:
        _say(f"pinocchio: {len(states)} states")
        res["pinocchio"] = run_pinocchio(cfg, states)
    if opts.profile:
        _say(f"profile: cProfile over {opts.profile} gait cycle(s)")
        res["profile"] = profile_core(cfg, opts.profile)
    del states
    res["core_process_peak_rss_bytes"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024.0
    want_ros = "ros" in sections or "realtime" in sections
    work = None
    if want_ros:
        available, reason = bringup_available()
        if not available:
            for key in ("ros", "realtime"):
                if key in sections:
                    res[key] = {"status": "skipped", "message": reason}
            res["footprint"] = {"notes": [f"ROS sections skipped: {reason}"]}
        else:
            work = Path(opts.work_dir) if opts.work_dir else Path(tempfile.mkdtemp(prefix="humanoid-gait-bench-"))
            work.mkdir(parents=True, exist_ok=True)
            _run_ros_sections(opts, sections, work, res)
    res["bench_wall_s"] = time.perf_counter() - wall0
    res["machine"]["load_average_at_end"] = list(os.getloadavg()) if hasattr(os, "getloadavg") else None
    table = build_table(res)
    res["table"] = table.rows
    output.parent.mkdir(parents=True, exist_ok=True)
    output.write_text(json.dumps(_clean(res), indent=1, ensure_ascii=False))
    print(table.render())
    if res.get("profile"):
        print(render_profile(res["profile"]))
    print(f"\n[bench] {res['bench_wall_s']:.0f} s; results: {output}")
    if work is not None:
        failed = any(r.get("status") == "failed" for r in res.get("ros", {}).get("runs", []))
        failed |= any(res.get(k, {}).get("status") == "failed" for k in ("realtime", "realtime_composed"))
        if opts.keep or opts.work_dir or failed:
            print(f"[bench] bags and logs kept in {work}")
        else:
            shutil.rmtree(work, ignore_errors=True)
    return 0


def _run_ros_sections(opts, sections, work: Path, res: dict) -> None:
    rb = RosBench(opts, work)
    runs: list[dict] = []
    ticks = int(round(opts.ros_seconds / TICK_PERIOD))
    problems: list[str] = []
    if "ros" in sections:
        _, _, tuning = graph_run_tuning()
        can_tune = bool(tuning["fifo_priority"] or tuning["wakeup_latency_us"] == 0)
        for rep in range(opts.repeats):
            for composed in (False, True):
                mode = "composed" if composed else "processes"
                _say(f"ros: empty pipeline, {mode}, {ticks} ticks (run {rep + 1}/{opts.repeats})")
                empty = (lambda c=composed, m=mode: rb.run_empty(f"empty-{m}", composed=c, ticks=ticks))
                typed = (lambda c=composed, m=mode: rb.run_empty(f"empty_typed-{m}", composed=c, ticks=ticks,
                                                                 typed=True))
                tuned = [] if not can_tune else [
                    lambda c=composed, m=mode: rb.run_empty(f"empty_tuned-{m}", composed=c, ticks=ticks, tuned=True),
                    lambda c=composed, m=mode: rb.run_empty(f"empty_typed_tuned-{m}", composed=c, ticks=ticks,
                                                            typed=True, tuned=True),
                    lambda c=composed, m=mode: rb.run_graph(f"graph_tuned-{m}", composed=c, seconds=opts.ros_seconds,
                                                            viz=opts.viz, tuned=True)]
                _say(f"ros: graph, {mode}, {opts.ros_seconds:g} s (run {rep + 1}/{opts.repeats})")
                graph = (lambda c=composed, m=mode: rb.run_graph(f"graph-{m}", composed=c,
                                                                 seconds=opts.ros_seconds, viz=opts.viz))
                for measure in (empty, typed, graph, *tuned):
                    # a failed run is recorded in `problems` and measured once more, so one stalled
                    # start-up (seen about once in four quick runs of the empty pipeline in separate
                    # processes on a loaded 2-core machine) does not leave a figure out
                    for attempt in range(2):
                        r = measure()
                        runs.append(r)
                        if r["status"] == "ok":
                            _say(f"  {r['run']}: {r.get('ticks_per_s', 0):.0f} ticks/s")
                            break
                        problems.append(f"{r['run']}: {r.get('message', 'failed')}"[:600])
                        _say(f"  {r['run']} failed{' (measuring again)' if attempt == 0 else ''}: "
                             f"{r.get('message', '')[:300]}")
        if "--no-viz" in BRINGUP_OPTIONS and not opts.viz:
            _say(f"ros: graph as bringup runs it by default (with the visualizer), processes, {opts.ros_seconds:g} s")
            runs.append(rb.run_graph("graph-viz-processes", composed=False, seconds=opts.ros_seconds, viz=True))
            r = runs[-1]
            if r["status"] != "ok":
                problems.append(f"{r['run']}: {r.get('message', 'failed')}"[:600])
            else:
                _say(f"  {r['run']}: {r.get('ticks_per_s', 0):.0f} ticks/s")
        best = {"graph": {}, "empty": {}, "empty_typed": {}, "graph_tuned": {}, "empty_tuned": {},
                "empty_typed_tuned": {}}
        for kind in best:
            for mode in ("processes", "composed"):
                ok = [r for r in runs if r["label"] == f"{kind}-{mode}" and r["status"] == "ok"
                      and _finite(r.get("ticks_per_s"))]
                if ok:
                    b = max(ok, key=lambda r: r["ticks_per_s"])
                    best[kind][mode] = {"ticks_per_s": b["ticks_per_s"], "run": b["run"],
                                        "all_ticks_per_s": [r["ticks_per_s"] for r in ok]}
        def ratios(graph: str, floor: str) -> dict:
            out = {}
            for mode in ("processes", "composed"):
                g, e = best[graph].get(mode, {}), best[floor].get(mode, {})
                out[mode] = (e["ticks_per_s"] / g["ticks_per_s"]) if g and e else None
            return out
        ratio, ratio_typed = ratios("graph", "empty"), ratios("graph", "empty_typed")
        tuned_ratios = {"ratio": ratios("graph_tuned", "empty_tuned"),
                        "ratio_typed": ratios("graph_tuned", "empty_typed_tuned"),
                        "rt_tuning": tuning} if can_tune else None
        contract = next((r.get("topology_matches_contract") for r in runs if "topology_matches_contract" in r), None)
        if contract is False:
            note = next(r.get("topology_note") for r in runs if r.get("topology_matches_contract") is False)
            problems.append(f"the empty pipeline no longer matches the graph's contract: {note}")
        viz_run = next((r for r in runs if r["label"] == "graph-viz-processes" and r["status"] == "ok"), None)
        res["ros"] = {"status": "ok" if all(ratio.values()) else "failed", "executor": opts.executor,
                      "visualizer": opts.viz or "--no-viz" not in BRINGUP_OPTIONS,
                      "graph_with_visualizer_ticks_per_s": viz_run["ticks_per_s"] if viz_run else None,
                      "sim_s": opts.ros_seconds, "repeats": opts.repeats, "graph": best["graph"],
                      "empty": best["empty"], "ratio": ratio, "empty_typed": best["empty_typed"],
                      "ratio_typed": ratio_typed, "topology_matches_contract": contract,
                      "tuned": dict(tuned_ratios, graph=best["graph_tuned"], empty=best["empty_tuned"],
                                    empty_typed=best["empty_typed_tuned"]) if tuned_ratios else None,
                      "ratio_note": "tick time ours / empty = empty ticks/s / graph ticks/s; empty: the stages "
                                    "publish and read serialized CDR (as ours do); empty_typed: rclpy message "
                                    "objects (rclpy serialises and deserialises)", "problems": problems,
                      "runs": runs}
    rt = None
    if "realtime" in sections:
        _say(f"realtime: graph paced at 100 Hz for {opts.rt_seconds:g} s, with a /clock probe")
        rt = rb.run_graph("graph-realtime", composed=False, seconds=opts.rt_seconds, real_time=True, probe=True,
                          viz=opts.viz)
        if rt["status"] != "ok":
            _say(f"  realtime run failed: {rt.get('message', '')[:300]}")
        res["realtime"] = rt
        if opts.rt_composed:
            _say(f"realtime: the same, --composed, {opts.rt_seconds:g} s")
            rtc = rb.run_graph("graph-realtime-composed", composed=True, seconds=opts.rt_seconds, real_time=True,
                               probe=True, viz=opts.viz)
            if rtc["status"] != "ok":
                _say(f"  realtime composed run failed: {rtc.get('message', '')[:300]}")
            res["realtime_composed"] = rtc
        _say(f"realtime: the delivery floor, one /clock publisher and the probe, {opts.rt_seconds:g} s")
        floor = rb.run_delivery_floor("delivery-floor", opts.rt_seconds)
        if floor["status"] != "ok":
            _say(f"  delivery floor run failed: {floor.get('message', '')[:300]}")
        res["realtime_delivery_floor"] = floor
    # footprint, from every run
    fp: dict = {"peak_rss_bytes": {}, "composed_peak_rss_bytes": {}, "notes": []}
    all_runs = runs + [r for r in (rt, res.get("realtime_composed")) if r]
    for r in all_runs:
        rss = r.get("peak_rss_bytes") or {}
        if r["label"].startswith("graph") and r["mode"] == "processes" and r["status"] == "ok":
            for name, b in rss.items():
                if name != "clock_probe":
                    fp["peak_rss_bytes"][name] = max(fp["peak_rss_bytes"].get(name, 0.0), b)
        elif r["label"].startswith("graph") and r["mode"] == "composed" and r["status"] == "ok":
            for name, b in rss.items():
                if name == "clock_probe":
                    continue
                fp["composed_peak_rss_bytes"][name] = max(fp["composed_peak_rss_bytes"].get(name, 0.0), b)
        elif r["label"] == "empty-processes" and rss:
            fp["empty_node_peak_rss_bytes"] = max([fp.get("empty_node_peak_rss_bytes", 0.0)] + list(rss.values()))
    if "bringup" in fp["peak_rss_bytes"]:
        fp["notes"].append("bringup = the supervisor process (no node) in processes mode")
    bag_rates = [r["bag_bytes_per_sim_s"] for r in all_runs
                 if r["label"].startswith("graph") and r["status"] == "ok" and r.get("bag_bytes_per_sim_s")]
    fp["bag_bytes_per_sim_s"] = max(bag_rates) if bag_rates else None
    if rt and rt.get("startup_to_first_tick_s") is not None:
        fp["startup_to_first_tick_s"] = rt["startup_to_first_tick_s"]
        if rt.get("probe_note"):
            fp["notes"].append(rt["probe_note"])
    ready = [r["ready_after_s"] for r in runs if r["label"] == "graph-processes" and r.get("ready_after_s")]
    if ready:
        fp["processes_ready_after_s"] = min(ready)
    ready = [r["ready_after_s"] for r in runs if r["label"] == "graph-composed" and r.get("ready_after_s")]
    if ready:
        fp["composed_startup_ready_s"] = min(ready)
    fp["rusage_children_maxrss_bytes"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024.0
    res["footprint"] = fp


def render_profile(prof: dict, top: int = 20) -> str:
    lines = [f"\n== core profile (cProfile, {prof['ticks']} ticks; µs per tick) ==",
             f"   {'own':>8} {'cum':>8} {'share':>6} {'calls/tick':>10}  function"]
    for r in prof["top_own"][:top]:
        lines.append(f"   {r['own_us_per_tick']:8.1f} {r['cumulative_us_per_tick']:8.1f} "
                     f"{100 * (r.get('own_share') or 0):5.1f}% {r['calls_per_tick']:10.1f}  "
                     f"{r['function']} ({r['where']})")
    lines.append("   -- cumulative, core functions --")
    for r in prof["top_cumulative_core"][:top]:
        lines.append(f"   {r['own_us_per_tick']:8.1f} {r['cumulative_us_per_tick']:8.1f} {'':>6} "
                     f"{r['calls_per_tick']:10.1f}  {r['function']} ({r['where']})")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    return run(build_parser().parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
