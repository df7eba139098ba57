"""The core section: every tick of the in-process runner timed, per phase type and per stage."""
from __future__ import annotations

import cProfile
import pstats
import sys
import time
from types import SimpleNamespace

import numpy as np

from humanoid_gait.errors import GaitError
from humanoid_gait.sim import build_stages, tick_once

from .common import stats, support_kind


def _timed(bound, name: str, current: dict, clock=time.perf_counter):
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

    def __init__(self, stage, timed: dict, current: dict, clock=time.perf_counter):
        object.__setattr__(self, "_stage", stage)
        for method, name in timed.items():
            object.__setattr__(self, method, _timed(getattr(stage, method), name, current, clock))

    def __getattr__(self, name):
        return getattr(self._stage, name)

    def __setattr__(self, name, value):
        setattr(self._stage, name, value)


class StageTimer:
    """Times the stage calls of `sim.tick_once` (and the plant's step) and sums them per tick: the
    methods are shadowed on the stage instance (the plant, whose attributes tick_once also reads), or
    the stage is put behind a proxy (frozen stages, only called). About 0.4 us per timed call, 8
    calls per tick. `clock`: time.perf_counter (wall) or time.thread_time (this thread's CPU time,
    which the other processes of a shared machine do not inflate; about 1.5 us per call here).
    Inside the computed torque, the double-support contact QP's build (its kernel) and solve are
    timed as well ("ds_qp_build", "ds_qp_solve": parts of computed_torque, not further stages)."""

    TIMED = {"selector": {"select": "select"},
             "plant": {"set_phase": "set_phase", "key_points": "key_points",
                       "key_point_velocities": "key_points", "step": "plant_step"},
             "reference": {"update": "reference"}, "controller": {"step": "opc"},
             "torque": {"compute": "computed_torque"}}
    NAMES = ("select", "set_phase", "key_points", "reference", "opc", "computed_torque", "plant_step")
    QP_PARTS = ("ds_qp_build", "ds_qp_solve")

    def __init__(self, stages, clock=time.perf_counter):
        self.current = dict.fromkeys(self.NAMES + self.QP_PARTS, 0.0)
        self.samples: dict[str, dict[str, list]] = {n: {"SS": [], "DS": []} for n in self.current}
        self.stages = SimpleNamespace(**vars(stages))
        dist = getattr(stages.torque, "distribution", None)
        if dist is not None:                  # the DS contact QP (control/contact_distribution.py)
            dist._qp_kernel = _timed(dist._qp_kernel, "ds_qp_build", self.current, clock)
            solver = dist.solver
            solver.solve = _timed(solver.solve, "ds_qp_solve", self.current, clock)
        for attr, timed in self.TIMED.items():
            stage = getattr(stages, attr)
            wrappers = {m: _timed(getattr(stage, m), name, self.current, clock) for m, name in timed.items()}
            try:
                for method, wrapper in wrappers.items():
                    setattr(stage, method, wrapper)
            except AttributeError:            # frozen: a proxy instead
                for method in wrappers:
                    stage.__dict__.pop(method, None)
                stage = _TimedStage(stage, timed, self.current, clock)
            setattr(self.stages, attr, stage)

    def begin(self) -> None:
        for name in self.current:
            self.current[name] = 0.0

    def commit(self, phase_type: str) -> None:
        for name, value in self.current.items():
            self.samples[name][phase_type].append(value)


def _core_pass(cfg: dict, cycles: int, collect_states: bool, clock=time.perf_counter,
               timed_stages: bool = True) -> dict:
    """One in-process run of `cycles` gait cycles, every tick timed by `clock` (see run_core);
    timed_stages False: the tick only (no per-stage clock reads)."""
    raw = build_stages(cfg)
    timer = StageTimer(raw, clock) if timed_stages else None
    st = timer.stages if timer else raw
    plant = raw.plant
    start_phase = previous = plant.phase
    completed = 0
    max_duration = 4.0 * max(cycles, 1) + 2.0
    walls, types, switched, states = [], [], [], []
    status, message = "ok", ""
    try:
        while True:
            if plant.t > max_duration:
                status, message = "stalled", f"{cycles} gait cycles not completed within {max_duration:.1f} s"
                break
            phase_before = plant.phase
            if timer:
                timer.begin()
            t0 = clock()
            phase, _pts, _vel, _ref, _u, torques = tick_once(st)
            # without states to copy, one clock read less on each side: the cycle count between
            # the two calls is a few comparisons, a clock read ~0.1 us (perf_counter) or ~1.5 us
            # (thread_time) here
            t1 = clock() if collect_states else 0.0
            if phase == start_phase and previous != start_phase:
                completed += 1
                if completed >= cycles:
                    break                       # as the runner: this tick is not stepped
            previous = phase
            if collect_states:
                state = (int(phase), plant.q.copy(), plant.qd.copy(), plant.root_origin.copy(),
                         np.array(torques, dtype=float))
            t2 = clock() if collect_states else 0.0
            st.plant.step(torques)
            t3 = clock()
            kind = support_kind(phase)
            walls.append((t1 - t0) + (t3 - t2))
            types.append(kind)
            switched.append(phase != phase_before)
            if timer:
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
        "tick_s": {"all": stats(walls_a), "SS": stats(walls_a[types_a == "SS"]),
                   "DS": stats(walls_a[types_a == "DS"]), "switch": stats(walls_a[switched_a])},
        "stage_median_s": {name: {k: (float(np.median(v)) if v else None) for k, v in by_type.items()}
                           for name, by_type in timer.samples.items()},
        "stage_mean_s": {name: float(np.mean(by_type["SS"] + by_type["DS"])) if by_type["SS"] + by_type["DS"] else None
                         for name, by_type in timer.samples.items()},
        "cpu": _cpu_figures(cfg, cycles, max(passes, 1)),
        "integrator": first["integrator"], "substeps": first["substeps"],
        "note": "tick = sim.tick_once (selector, set_phase, key points, reference, OPC, computed torque) "
                "+ plant.step (direct dynamics with all reactions, integration, loop projection); "
                "recording excluded",
    }
    return result, first["states"]


def _per_tick_min(arrays: list) -> np.ndarray | None:
    """Each tick's smallest value over passes of the same (deterministic) run; None when the passes differ."""
    if not arrays or any(a.shape != arrays[0].shape for a in arrays):
        return None
    return np.min(np.vstack(arrays), axis=0)


def _cpu_figures(cfg: dict, cycles: int, passes: int) -> dict:
    """The core's CPU time (time.thread_time: this thread's, so the other processes on a shared
    machine do not count; only their pressure on the caches and memory does). `passes` passes
    timing the tick only, for the real-time factor, and `passes` with every stage timed (each
    clock read ~1.5 us, so the stages' sum is ~20 us more than the tick); each tick's best pass."""
    clock = time.thread_time
    plain = [_core_pass(cfg, cycles, False, clock, timed_stages=False) for _ in range(passes)]
    staged = [_core_pass(cfg, cycles, False, clock) for _ in range(passes)]
    types, dt = plain[0]["types"], plain[0]["dt"]
    ticks = _per_tick_min([r["walls"] for r in plain])
    if ticks is None:
        ticks = plain[0]["walls"]
    out = {"clock": "time.thread_time", "passes": passes, "ticks": int(ticks.size),
           "cpu_s": float(ticks.sum()),
           "real_time_factor": float(ticks.size * dt / ticks.sum()) if ticks.size else float("nan"),
           "tick_s": {"all": stats(ticks), "SS": stats(ticks[types == "SS"]), "DS": stats(ticks[types == "DS"])},
           "stage_mean_s": {}, "stage_mean_by_kind_s": {}}
    stypes = staged[0]["types"]
    names = staged[0]["timer"].samples.keys()
    for name in names:
        per = _per_tick_min([np.asarray(r["timer"].samples[name]["SS"] + r["timer"].samples[name]["DS"], float)
                             for r in staged])
        if per is None or not per.size:
            continue
        # samples are kept per kind, SS first: rebuild the kinds in that order
        kinds = np.array(["SS"] * len(staged[0]["timer"].samples[name]["SS"])
                         + ["DS"] * len(staged[0]["timer"].samples[name]["DS"]))
        out["stage_mean_s"][name] = float(per.mean())
        out["stage_mean_by_kind_s"][name] = {k: (float(per[kinds == k].mean()) if (kinds == k).any() else None)
                                             for k in ("SS", "DS")}
    n_ds = int((stypes == "DS").sum())
    qp = [out["stage_mean_by_kind_s"].get(k, {}).get("DS") for k in StageTimer.QP_PARTS]
    if n_ds and all(v is not None for v in qp) and sum(qp) > 0.0:
        out["ds_qp_per_ds_tick_s"] = {"build": qp[0], "solve": qp[1], "total": qp[0] + qp[1]}
        out["ds_qp_per_tick_s"] = (qp[0] + qp[1]) * n_ds / stypes.size
    return out


def profile_core(cfg: dict, cycles: int, top: int = 25) -> dict:
    """cProfile of the core ticks (`cycles` gait cycles); the top functions by own time."""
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
    by_cum = sorted((r for r in rows if "humanoid_gait" in r["where"] and "benchmarks/" not in r["where"]),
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
