"""`humanoid-gait sweep STUDY.yaml`: every trial of a study, on a local process pool or Ray, into one
results table (study/store.py). An interrupted sweep (Ctrl-C, a kill) resumes when run again with the
same study and --out: the trials already finished are not run again.

Exit codes: 0 every trial has a row (whatever its status), 1 interrupted, 2 a mistake in the study file
or the options (nothing ran).
"""
from __future__ import annotations

import argparse
import signal
import sys
from pathlib import Path

from ..config import ConfigError
from .engines import available_cpus


def add_engine_options(p: argparse.ArgumentParser) -> None:
    p.add_argument("--engine", choices=("local", "ray"), default="local",
                   help="local: a process pool on this machine (default); ray: Ray (a local one started here, "
                        "or --address)")
    p.add_argument("--workers", type=int, default=None,
                   help=f"worker processes (default: the CPUs this process may use, here {available_cpus()})")
    p.add_argument("--address", default=None, help="with --engine ray: the address of a running Ray cluster")


def study_parser(command: str, doc: str, study_help: str, out_default: str) -> argparse.ArgumentParser:
    """The options sweep and tune share: the study file, the results directory, the engine."""
    p = argparse.ArgumentParser(prog=f"humanoid-gait {command}", description=doc.split("\n\n")[0])
    p.add_argument("study", help=study_help)
    p.add_argument("--out", default=None, help=f"results directory (default ./<study name>-{out_default})")
    p.add_argument("--fresh", action="store_true", help="discard the results directory's earlier trials")
    add_engine_options(p)
    return p


def build_parser() -> argparse.ArgumentParser:
    p = study_parser("sweep", __doc__, "study file (YAML; see docs/studies.md)", "results")
    p.add_argument("--max-trials", type=int, default=None, help="run at most this many of the remaining trials")
    return p


class Interrupted(BaseException):
    pass


def _raise_interrupt(signum, _frame):
    raise Interrupted(signal.Signals(signum).name)


def run_tasks(engine, tasks, store, progress):
    """Run tasks on the engine, each row into the store as it arrives. SIGINT/SIGTERM end the study
    between two results (the finished rows are kept)."""
    old = {s: signal.signal(s, _raise_interrupt) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        for task in tasks:
            store.log("submit", trial=task["trial"]["trial"])
        for _task, row in engine.run(tasks):
            store.write(row)
            progress.update(row)
            yield row
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def start_engine(engine, command: str) -> bool:
    """Start the engine; False (after a one-line message) when its package is missing."""
    try:
        engine.start()
    except ImportError as exc:
        print(f"humanoid-gait {command}: --engine {engine.name} needs {exc.name or exc} "
              f"(pip install -r requirements.txt)", file=sys.stderr)
        return False
    return True


def study_tasks(study, trials) -> list[dict]:
    return [{"study": study.raw, "study_path": str(study.path) if study.path else None,
             "trial": {"trial": t.trial, "point": t.point, "repeat": t.repeat, "seed": t.seed,
                       "params": t.params}} for t in trials]


def main(argv: list[str] | None = None) -> int:
    args = build_parser().parse_args(argv)
    from .engines import make_engine
    from .progress import StudyProgress
    from .spec import load_study
    from .store import ResultStore
    try:
        import pyarrow  # noqa: F401  (the results table; checked before any trial runs)
    except ImportError:
        print("humanoid-gait sweep: needs pyarrow (pip install -r requirements.txt)", file=sys.stderr)
        return 2
    try:
        if args.workers is not None and args.workers < 1:
            raise ConfigError(f"--workers = {args.workers}: expected a whole number >= 1")
        study = load_study(args.study)
        trials = study.trials()
        engine = make_engine(args.engine, args.workers, args.address)
        out = Path(args.out or f"{study.name}-results")
        store = ResultStore(out, study, fresh=args.fresh)
    except (ConfigError, ValueError) as exc:
        print(f"humanoid-gait sweep: {exc}", file=sys.stderr)
        return 2
    done = store.done_trials()
    todo = [t for t in trials if t.trial not in done]
    if args.max_trials is not None:
        todo = todo[:max(0, args.max_trials)]
    print(f"[sweep] {study.name}: {len(trials)} trials, {len(done)} already done, {len(todo)} to run "
          f"({engine.name}, {args.workers or 'all'} workers) -> {out}", file=sys.stderr)
    progress = StudyProgress(len(trials), len(done), "sweep")
    code = 0
    try:
        if todo:
            if not start_engine(engine, "sweep"):
                return 2
            for _ in run_tasks(engine, study_tasks(study, todo), store, progress):
                pass
    except (Interrupted, KeyboardInterrupt) as exc:
        print(f"\n[sweep] interrupted ({exc or 'SIGINT'}): {len(store.done_trials())} of {len(trials)} trials "
              f"done; run the same command again to resume", file=sys.stderr)
        code = 1
    finally:
        engine.close(abort=code != 0)
    table = store.consolidate()
    store.close()
    rows = store.rows()
    failed = sum(r.get("status") != "ok" for r in rows)
    print(f"[sweep] {len(rows)} rows ({failed} not ok) -> {table}", file=sys.stderr)
    return code
