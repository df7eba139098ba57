"""One trial, in a worker: resolve its config, run it, and turn the run into one flat result row.

A task is a plain dict (picklable, the same for every engine): the study file's dict (`study`), the
path it came from, the trial (id, point, repeat, seed, params) and, for tune, pruning thresholds.
`run_task(task)` never raises: a config mistake, a diverging run or any exception of a plug-in becomes
a row whose `status` says what happened and `reason` why.

status: ok (the run ended by its rule: the cycles walked or the seconds simulated), failed (the
walker failed: diverging, singular, contact violated, no starting posture), stalled (the cycles did
not complete in time), pruned (tune stopped it at a cycle boundary), error (the trial's config was
wrong or the evaluator raised). sustainable: ok and every wanted cycle walked.

Metrics (the one definitions in runner/metrics.py and dynamics/contact.py): cycles, ticks, duration,
distance, speed, tracking RMS (overall and per output), peak torques, mechanical and positive work,
cost of transport, contact feasibility (feasible fraction, largest load change, first violation
tick, smallest CoP margin, largest friction and yaw demands, smallest normal force).

A plug-in evaluator (`run.evaluator: package.module:function`) is called as fn(cfg, context) with
context a TrialContext and returns a dict of metrics (status, reason and cycles optional).
"""
from __future__ import annotations

import importlib
import json
import math
import os
import socket
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..config import ConfigError
from ..model.names import JOINT_NAMES

_WARM = {"done": False}


@dataclass
class TrialContext:
    trial: int
    point: int
    repeat: int
    seed: int
    params: dict
    run: dict                        # the study's run section
    run_length: dict                 # Simulation.run's cycles / duration / max_duration
    options: dict = field(default_factory=dict)
    prune: dict | None = None        # {"objective", "direction", "thresholds": {cycle: value}}
    intermediate: list = field(default_factory=list)     # [(cycle, value)] reported


def worker_setup() -> None:
    """Once per worker process: one BLAS thread (several workers share the cores) and the compiled
    kernels loaded, so the first trial does not pay for them."""
    if _WARM["done"]:
        return
    for var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
        os.environ[var] = "1"
    from threadpoolctl import threadpool_limits
    threadpool_limits(limits=1)
    from .. import compiled
    compiled.warm()
    _WARM["done"] = True


def run_task(task: dict) -> dict:
    """The result row of one trial (never raises)."""
    worker_setup()
    from .spec import StudyError, study_from_dict
    t0, cpu0 = time.perf_counter(), time.process_time()
    tr = task["trial"]
    row = {"trial": tr["trial"], "point": tr["point"], "repeat": tr["repeat"], "seed": tr["seed"],
           "status": "error", "reason": "", "sustainable": False, "config": None}
    for name, value in tr["params"].items():
        row[f"param.{name}"] = value
    try:
        study = _study_of(task, study_from_dict)
        cfg = study.config_for(tr["params"])
        row["config"] = json.dumps(cfg, sort_keys=True)
        ctx = TrialContext(trial=tr["trial"], point=tr["point"], repeat=tr["repeat"], seed=tr["seed"],
                           params=tr["params"], run=study.run, run_length=study.run_length(),
                           options=dict(study.run.get("options") or {}), prune=task.get("prune"))
        np.random.seed(tr["seed"] % 2 ** 32)          # for plug-ins that draw random numbers
        evaluator = load_evaluator(study.run.get("evaluator"))
        metrics = evaluator(cfg, ctx)
        if study.metrics is not None:          # the study keeps these (status, reason, cycles always)
            keep = set(study.metrics) | {"status", "reason", "cycles", "cycles_wanted", "sustainable"}
            metrics = {k: v for k, v in metrics.items() if k in keep}
        row.update(metrics)
        row["intermediate"] = json.dumps(ctx.intermediate) if ctx.intermediate else None
        every = int(study.run.get("graph_every") or 0)
        if every and tr["trial"] % every == 0:
            from .graph import run_graph
            row.update(run_graph(cfg, study, ctx))
    except (ConfigError, StudyError) as exc:
        row["status"], row["reason"] = "error", f"config: {exc}"
    except Exception as exc:                           # a plug-in's bug is the trial's failure, not the study's
        tb = traceback.extract_tb(exc.__traceback__)
        where = f" at {Path(tb[-1].filename).name}:{tb[-1].lineno}" if tb else ""
        row["status"], row["reason"] = "error", f"{type(exc).__name__}: {exc}{where}"
    row["wall_time_s"] = time.perf_counter() - t0
    row["cpu_time_s"] = time.process_time() - cpu0
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return {k: _plain(v) for k, v in row.items()}


_STUDIES: dict = {}


def _study_of(task: dict, parse):
    """The task's study, parsed once per worker (the points were checked by the command)."""
    key = json.dumps([task["study"], task.get("study_path")], sort_keys=True, default=str)
    if key not in _STUDIES:
        path = Path(task["study_path"]) if task.get("study_path") else None
        _STUDIES.clear()
        _STUDIES[key] = parse(task["study"], path, check=False)
    return _STUDIES[key]


def _plain(v):
    if isinstance(v, (np.floating,)):
        v = float(v)
    if isinstance(v, np.integer):
        return int(v)
    if isinstance(v, np.bool_):
        return bool(v)
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


def load_evaluator(spec: str | None):
    if not spec:
        return simulate
    module, _, attr = str(spec).partition(":")
    if not module or not attr:
        raise ConfigError(f"run.evaluator = {spec!r}: expected 'package.module:function'")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"run.evaluator = {spec!r}: {exc}") from None


# --- the in-process runner ------------------------------------------------------------------------
def simulate(cfg: dict, ctx: TrialContext) -> dict:
    """The default evaluator: humanoid_gait.sim's Simulation for the study's run length."""
    from ..sim import Simulation
    sim = Simulation(cfg)
    body_weight = sim.stages.model.params.weight
    mass = sim.stages.model.params.total_mass
    gravity = sim.stages.model.params.gravity
    on_cycle = None
    if ctx.prune:
        on_cycle = _pruning_hook(ctx, body_weight, mass, gravity)
    rec = sim.run(**ctx.run_length, on_cycle=on_cycle)
    out = run_metrics(rec.rows, body_weight, mass, gravity)
    wanted = ctx.run_length.get("cycles")
    status = {"ok": "ok", "failed": "failed", "stalled": "stalled", "stopped": "pruned"}.get(rec.status, rec.status)
    out.update(status=status, reason=rec.message, cycles=int(rec.cycles), ticks=int(rec.n_ticks),
               cycles_wanted=wanted,
               sustainable=bool(status == "ok" and (wanted is None or rec.cycles >= wanted)))
    return out


def run_metrics(rows, body_weight: float, mass: float, gravity: float) -> dict:
    """The study's flat metrics of a run's rows (see the module docstring)."""
    from ..dynamics.contact import summarize_contacts
    from ..model.phases import PHASES
    from ..runner import metrics as m
    rows = {k: np.asarray(v) for k, v in rows.items()}
    out: dict = {}
    if len(rows.get("t", ())) < 2:
        return out
    travel = m.distance(rows)
    out.update(distance_m=travel, duration_s=m.duration(rows), speed_m_s=m.speed(rows))
    out["tracking_rms_m"] = m.tracking_rms_overall(rows)
    for lab, v in m.tracking_rms(rows).items():
        out[f"tracking_rms.{lab}"] = v
    peaks = m.peak_torques(rows)
    out["peak_torque_max_Nm"] = max(peaks.values())
    for j in JOINT_NAMES:
        out[f"peak_torque.{j}"] = peaks[j]
    work = m.work_metrics(rows, mass, gravity, travel)
    out.update(mechanical_work_J=work["mechanical_work_J"], positive_work_J=work["positive_work_J"],
               cost_of_transport=work["cost_of_transport"])
    if "contact" in rows and len(rows["contact"]):
        c = summarize_contacts(rows["phase"], rows["contact"], body_weight, PHASES)
        phases = c["per_phase"].values()
        out.update(contact_feasible_fraction=c["feasible_fraction"],
                   contact_max_load_change_bw_per_tick=c["max_load_change_bw_per_tick"],
                   contact_first_violation_tick=c["first_violation_tick"],
                   contact_min_cop_margin_m=min((p["min_cop_margin_m"] for p in phases), default=None),
                   contact_max_friction_demand=max((p["max_friction_demand"] for p in phases), default=None),
                   contact_max_yaw_demand=max((p["max_yaw_demand"] for p in phases), default=None),
                   contact_min_normal_force_bw=min((p["min_normal_force_bw"] for p in phases), default=None))
    return out


def _pruning_hook(ctx: TrialContext, body_weight, mass, gravity):
    """on_cycle for Simulation.run: report the objective of the run so far at each cycle; stop when it
    is worse than the threshold the tuner gave for that cycle (its median pruner's)."""
    objective = ctx.prune["objective"]
    sign = 1.0 if ctx.prune.get("direction", "minimize") == "minimize" else -1.0
    thresholds = {int(k): float(v) for k, v in (ctx.prune.get("thresholds") or {}).items()}

    def hook(rec, completed: int) -> bool:
        value = run_metrics(rec.rows, body_weight, mass, gravity).get(objective)
        if value is None:
            return False
        ctx.intermediate.append((int(completed), float(value)))
        limit = thresholds.get(int(completed))
        return limit is not None and sign * value > sign * limit
    return hook
