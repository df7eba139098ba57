"""`humanoid-gait tune STUDY.yaml`: Optuna over the study's parameters for an objective with constraints;
the best parameters are written as a config file that `bringup --walker-config` (and sim --params) reads.

    tune:
      sampler: tpe              # tpe | cmaes | random
      trials: 40
      batch: 2                  # trials asked at once (default 1); the result depends on it, not on --workers
      objective: cost_of_transport
      direction: minimize       # or maximize
      constraints:              # a trial violating one is feasible = false, its value penalised
        - {metric: cycles, min: 10}
        - {metric: tracking_rms_m, max: 0.01}
      pruner: {startup_trials: 5, warmup_cycles: 1}    # or none (default: this median rule)
      penalty: 1.0e6            # value of a run that fell or left a constraint (+ how far it left it)

Reproducible: the sampler is seeded with the study's seed, trials are asked in batches of `batch` and
told in trial order, so the same study gives the same trials on any engine and any number of workers.
Pruning: a trial reports the objective of its run so far at every completed gait cycle (Optuna's
intermediate values); a trial whose value at a cycle is worse than the median of the completed trials
at that cycle (after startup_trials, from warmup_cycles on) is stopped there and told as PRUNED. A run
that falls before its cycles is COMPLETE with the penalty (Optuna learns that region is bad).
Results: RESULTS/trials.parquet (one row per trial, as sweep's plus the Optuna state and value),
RESULTS/best.yaml, RESULTS/optuna.journal (Optuna's storage; a run again resumes the study).
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..config import ConfigError, flatten, load_config
from .sweep import Interrupted, run_tasks, start_engine, study_parser, study_tasks

SAMPLERS = ("tpe", "cmaes", "random")
TUNE_KEYS = {"sampler", "trials", "batch", "objective", "direction", "constraints", "pruner", "penalty"}


def build_parser() -> argparse.ArgumentParser:
    p = study_parser("tune", __doc__, "study file with a tune: section (docs/studies.md)", "tune")
    p.add_argument("--trials", type=int, default=None, help="override tune.trials")
    return p


class TuneSpec:
    def __init__(self, study):
        from .spec import StudyError
        t = study.tune
        if not t:
            raise StudyError("tune: the study file has no tune: section")
        bad = set(t) - TUNE_KEYS
        if bad:
            raise StudyError(f"tune: unknown key(s) {sorted(bad)} (expected {sorted(TUNE_KEYS)})")
        self.sampler = str(t.get("sampler", "tpe"))
        if self.sampler not in SAMPLERS:
            raise StudyError(f"tune.sampler = {self.sampler!r}: expected one of {', '.join(SAMPLERS)}")
        self.trials = int(t.get("trials", 20))
        self.batch = int(t.get("batch", 1))
        if self.trials < 1 or self.batch < 1:
            raise StudyError("tune.trials and tune.batch: expected whole numbers >= 1")
        self.objective = str(t.get("objective", "cost_of_transport"))
        self.direction = str(t.get("direction", "minimize"))
        if self.direction not in ("minimize", "maximize"):
            raise StudyError(f"tune.direction = {self.direction!r}: expected minimize or maximize")
        self.constraints = []
        for i, c in enumerate(t.get("constraints") or []):
            if not isinstance(c, dict) or "metric" not in c or not ({"min", "max"} & set(c)):
                raise StudyError(f"tune.constraints[{i}]: expected {{metric: NAME, min: X}} or {{..., max: X}}")
            self.constraints.append(c)
        pr = t.get("pruner", {})
        self.pruner = None if pr in (None, "none", False) else {"startup_trials": int((pr or {}).get("startup_trials", 5)),
                                                                "warmup_cycles": int((pr or {}).get("warmup_cycles", 1))}
        self.penalty = float(t.get("penalty", 1.0e6))
        if not study.run.get("evaluator"):       # the runner's columns (a plug-in names its own)
            from .spec import METRIC_COLUMNS
            known = set(METRIC_COLUMNS) | {"sustainable"}
            for what, name in [("objective", self.objective)] + [(f"constraints[{i}].metric", c["metric"])
                                                                 for i, c in enumerate(self.constraints)]:
                if name not in known:
                    import difflib
                    near = difflib.get_close_matches(name, sorted(known), n=1)
                    raise StudyError(f"tune.{what} = {name!r}: not a metric of the runner"
                                     + (f" (did you mean {near[0]}?)" if near else ""))
        if study.metrics is not None:
            dropped = [m for m in [self.objective] + [c["metric"] for c in self.constraints]
                       if m not in study.metrics and m not in ("cycles", "sustainable")]
            if dropped:
                raise StudyError(f"metrics: the study drops {dropped}, which tune needs")
        if not study.parameters:
            raise StudyError("tune: the study has no parameters to tune")
        for p in study.parameters:
            if p.values is None and p.integer is False and p.low is None:
                raise StudyError(f"parameters.{p.name}: tune needs values or low/high")

    def violation(self, row: dict) -> float:
        """How far a row is outside the constraints (0: inside); a missing metric counts as 1."""
        total = 0.0
        for c in self.constraints:
            v = row.get(c["metric"])
            if v is None or (isinstance(v, float) and math.isnan(v)):
                total += 1.0
                continue
            v = float(v)
            if "min" in c and v < float(c["min"]):
                total += (float(c["min"]) - v) / max(abs(float(c["min"])), 1e-12)
            if "max" in c and v > float(c["max"]):
                total += (v - float(c["max"])) / max(abs(float(c["max"])), 1e-12)
        return total

    def value(self, row: dict) -> tuple[float, bool]:
        """(value told to Optuna, feasible)."""
        sign = 1.0 if self.direction == "minimize" else -1.0
        v = row.get(self.objective)
        ok = row.get("status") == "ok" and v is not None
        violation = self.violation(row) if ok else 1.0
        if ok and violation == 0.0:
            return float(v), True
        base = float(v) if ok else 0.0
        return base + sign * self.penalty * (1.0 + violation), False


def make_sampler(kind: str, seed: int):
    import optuna
    if kind == "tpe":
        return optuna.samplers.TPESampler(seed=seed)
    if kind == "cmaes":
        import warnings
        with warnings.catch_warnings():          # consider_pruned_trials is marked experimental
            warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
            return optuna.samplers.CmaEsSampler(seed=seed, consider_pruned_trials=True)
    return optuna.samplers.RandomSampler(seed=seed)


def suggest(trial, p):
    if p.values is not None:
        return trial.suggest_categorical(p.name, p.values)
    if p.integer:
        return trial.suggest_int(p.name, int(p.low), int(p.high), log=p.log)
    return trial.suggest_float(p.name, p.low, p.high, log=p.log)


def thresholds(study, spec: TuneSpec) -> dict:
    """The median pruner's limit per cycle: the median of the completed trials' intermediate values."""
    import numpy as np
    import optuna
    if spec.pruner is None:
        return {}
    done = [t for t in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,))
            if t.user_attrs.get("feasible")]
    if len(done) < spec.pruner["startup_trials"]:
        return {}
    steps = sorted({s for t in done for s in t.intermediate_values})
    return {int(s): float(np.median([t.intermediate_values[s] for t in done if s in t.intermediate_values]))
            for s in steps if s >= spec.pruner["warmup_cycles"]}


def best_config_text(study_spec, params: dict, row: dict, spec: TuneSpec) -> str:
    """The best trial's config as a ROS 2 parameter file: the keys that differ from config/walker.yaml."""
    import yaml
    cfg = study_spec.config_for(params)
    defaults = flatten(load_config())
    changed = {k: v for k, v in flatten(cfg).items() if defaults.get(k) != v}
    nested: dict = {}
    for key, value in changed.items():
        node = nested
        parts = key.split(".")
        for part in parts[:-1]:
            node = node.setdefault(part, {})
        node[parts[-1]] = value
    header = (f"# Best trial {row.get('trial')} of `humanoid-gait tune` ({study_spec.name}): "
              f"{spec.objective} = {row.get(spec.objective)!r} ({spec.direction}), constraints "
              f"{spec.constraints or 'none'}.\n# Tuned: " + ", ".join(f"{k} = {v!r}" for k, v in params.items())
              + "\n# Use: humanoid-gait bringup --walker-config THIS_FILE")
    return header + "\n" + yaml.safe_dump({"/**": {"ros__parameters": nested}}, sort_keys=False,
                                       default_flow_style=None, width=110)


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .engines import make_engine
    from .progress import StudyProgress
    from .spec import Trial, load_study, trial_seed
    from .store import ResultStore, write_table
    try:
        study_spec = load_study(args.study)
        spec = TuneSpec(study_spec)
        if args.trials is not None:
            spec.trials = int(args.trials)
        engine = make_engine(args.engine, args.workers, args.address)
        out = Path(args.out or f"{study_spec.name}-tune")
        store = ResultStore(out, study_spec, fresh=args.fresh, kind="tune")
    except (ConfigError, ValueError) as exc:
        print(f"humanoid-gait tune: {exc}", file=sys.stderr)
        return 2
    try:
        import optuna
        import pyarrow  # noqa: F401  (the trials table)
    except ImportError as exc:
        print(f"humanoid-gait tune: needs {exc.name} (pip install -r requirements.txt)", file=sys.stderr)
        return 2
    from optuna.storages import JournalStorage
    from optuna.storages.journal import JournalFileBackend
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    storage = JournalStorage(JournalFileBackend(str(out / "optuna.journal")))
    study = optuna.create_study(study_name=study_spec.name, storage=storage, load_if_exists=True,
                                direction=spec.direction, sampler=make_sampler(spec.sampler, study_spec.seed))
    running = study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,))
    for t in running:                         # asked by an interrupted session: its result is lost
        study.tell(t.number, state=optuna.trial.TrialState.FAIL)
    n_done = len([t for t in study.get_trials(deepcopy=False) if t.state.is_finished()])
    progress = StudyProgress(spec.trials, min(n_done, spec.trials), "tune")
    print(f"[tune] {study_spec.name}: {spec.sampler}, {spec.trials} trials ({n_done} done), batch {spec.batch}, "
          f"{spec.objective} {spec.direction} -> {out}", file=sys.stderr)
    code = 0
    try:
        if not start_engine(engine, "tune"):
            return 2
        while True:
            n_done = len([t for t in study.get_trials(deepcopy=False) if t.state.is_finished()])
            if n_done >= spec.trials:
                break
            limits = thresholds(study, spec)
            asked = [study.ask() for _ in range(min(spec.batch, spec.trials - n_done))]
            trials = [Trial(trial=t.number, point=t.number, repeat=0, seed=trial_seed(study_spec.seed, t.number, 0),
                            params={p.name: suggest(t, p) for p in study_spec.parameters}) for t in asked]
            tasks = study_tasks(study_spec, trials)
            if spec.pruner is not None:
                for task in tasks:
                    task["prune"] = {"objective": spec.objective, "direction": spec.direction, "thresholds": limits}
            rows = {r["trial"]: r for r in run_tasks(engine, tasks, store, progress)}
            for t in asked:                                   # told in trial order: reproducible
                tell(study, t, rows[t.number], spec)
    except (Interrupted, KeyboardInterrupt) as exc:
        print(f"\n[tune] interrupted ({exc or 'SIGINT'}); run the same command again to go on", file=sys.stderr)
        code = 1
    finally:
        engine.close(abort=code != 0)
    rows = store.rows()
    by_number = {t.number: t for t in study.get_trials(deepcopy=False)}
    for r in rows:
        t = by_number.get(r["trial"])
        if t is not None:
            r.update(optuna_state=t.state.name, optuna_value=t.value, feasible=bool(t.user_attrs.get("feasible")))
    write_table(rows, out / "trials.parquet")
    store.close()
    feasible = [r for r in rows if r.get("feasible")]
    if not feasible:
        print(f"[tune] no feasible trial among {len(rows)}; no best.yaml written", file=sys.stderr)
        return code or 1
    sign = 1.0 if spec.direction == "minimize" else -1.0
    best = min(feasible, key=lambda r: (sign * float(r[spec.objective]), r["trial"]))
    params = {p.name: best[f"param.{p.name}"] for p in study_spec.parameters}
    (out / "best.yaml").write_text(best_config_text(study_spec, params, best, spec))
    print(f"[tune] best: trial {best['trial']}, {spec.objective} = {best[spec.objective]:.6g}, "
          + ", ".join(f"{k} = {v:.6g}" if isinstance(v, float) else f"{k} = {v}" for k, v in params.items())
          + f" -> {out / 'best.yaml'}", file=sys.stderr)
    return code


def tell(study, trial, row: dict, spec: TuneSpec) -> None:
    import json
    import optuna
    for step, value in json.loads(row.get("intermediate") or "[]"):
        trial.report(float(value), int(step))
    if row.get("status") == "pruned":
        trial.set_user_attr("feasible", False)
        study.tell(trial, state=optuna.trial.TrialState.PRUNED)
        return
    value, feasible = spec.value(row)
    trial.set_user_attr("feasible", feasible)
    trial.set_user_attr("status", row.get("status"))
    study.tell(trial, value)
