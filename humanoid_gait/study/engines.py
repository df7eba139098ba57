"""Where trials run: a local process pool (the default, no service) or Ray.

Both take tasks (dicts, trial.run_task's input) and yield (task, row) as trials finish, with at most
`in_flight` tasks submitted at once, so an interruption loses little and results are written as they
come. Each worker pins BLAS to one thread (trial.worker_setup). Rows depend only on the task, never on
the engine or the worker that ran it.
"""
from __future__ import annotations

import multiprocessing
import os
from collections import deque
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool

from .trial import run_task, worker_setup

PR_SET_PDEATHSIG = 1
BLAS_ENV = {"OPENBLAS_NUM_THREADS": "1", "OMP_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def available_cpus() -> int:
    """The CPUs this process may run on (its affinity), else os.cpu_count()."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):
        return max(1, os.cpu_count() or 1)


def _pool_worker_init() -> None:
    """A pool worker leaves Ctrl-C to the command (it ends the study between two results) and ends
    with it: SIGTERM when the command's process dies, even by SIGKILL (Linux)."""
    import ctypes
    import signal
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_DFL)
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(PR_SET_PDEATHSIG, int(signal.SIGTERM))
    except (OSError, AttributeError):
        pass
    worker_setup()


def _crash_row(task: dict, reason: str) -> dict:
    tr = task["trial"]
    row = {"trial": tr["trial"], "point": tr["point"], "repeat": tr["repeat"], "seed": tr["seed"],
           "status": "error", "reason": reason, "sustainable": False, "config": None}
    row.update({f"param.{k}": v for k, v in tr["params"].items()})
    return row


class LocalEngine:
    """A pool of `workers` processes on this machine (fork where the platform has it: the workers
    start with the parent's imported modules)."""

    name = "local"

    def __init__(self, workers: int | None = None):
        self.workers = int(workers or available_cpus())
        self.pool = None

    def start(self) -> None:
        os.environ.update(BLAS_ENV)
        methods = multiprocessing.get_all_start_methods()
        ctx = multiprocessing.get_context("fork" if "fork" in methods else "spawn")
        self.pool = ProcessPoolExecutor(max_workers=self.workers, mp_context=ctx, initializer=_pool_worker_init)

    def run(self, tasks, in_flight: int | None = None):
        """Yield (task, row) as trials finish. A worker process that dies takes its trial with it:
        the trials in flight are retried once on a new pool; one that breaks a pool twice is an error row."""
        pending = deque(tasks)
        limit = int(in_flight or 2 * self.workers)
        futures: dict = {}
        retried: set[int] = set()
        while pending or futures:
            while pending and len(futures) < limit:
                task = pending.popleft()
                futures[self.pool.submit(run_task, task)] = task
            done, _ = wait(list(futures), return_when=FIRST_COMPLETED)
            broken = []
            for fut in done:
                task = futures.pop(fut)
                try:
                    yield task, fut.result()
                except BrokenProcessPool:
                    broken.append(task)
            if broken:
                broken += list(futures.values())
                futures.clear()
                self.close()
                self.start()
                for task in broken:
                    tid = task["trial"]["trial"]
                    if tid in retried:
                        yield task, _crash_row(task, "error: the worker process died running this trial")
                    else:
                        retried.add(tid)
                        pending.appendleft(task)

    def close(self, abort: bool = False) -> None:
        """End the pool; `abort`: end the workers' running trials too (an interrupted study)."""
        if self.pool is None:
            return
        if abort:
            for proc in list(getattr(self.pool, "_processes", {}).values()):   # our own children, by PID
                if proc.is_alive():
                    proc.terminate()
        self.pool.shutdown(wait=not abort, cancel_futures=True)
        self.pool = None


class RayEngine:
    """Ray: a local Ray started here (usage statistics and metrics export off), or the cluster at
    `address`. One task per trial, `workers` CPUs (default: the cluster's)."""

    name = "ray"

    def __init__(self, workers: int | None = None, address: str | None = None):
        self.workers = workers
        self.address = address
        self.started_here = False

    def start(self) -> None:
        os.environ.setdefault("RAY_USAGE_STATS_ENABLED", "0")
        os.environ.setdefault("RAY_enable_metrics_collection", "0")
        os.environ.update(BLAS_ENV)
        import ray                    # only this engine imports Ray
        self.ray = ray
        env = {"env_vars": dict(BLAS_ENV, RAY_USAGE_STATS_ENABLED="0")}
        path = os.environ.get("PYTHONPATH")
        if path:
            env["env_vars"]["PYTHONPATH"] = path
        kwargs = dict(include_dashboard=False, log_to_driver=False, runtime_env=env, configure_logging=False)
        if self.address:
            ray.init(address=self.address, **kwargs)
        else:
            ray.init(num_cpus=self.workers or available_cpus(), **kwargs)
            self.started_here = True
        if not self.workers:
            self.workers = int(ray.cluster_resources().get("CPU", 1))
        self.remote = ray.remote(num_cpus=1, max_retries=1)(run_task)

    def run(self, tasks, in_flight: int | None = None):
        ray = self.ray
        pending = deque(tasks)
        limit = int(in_flight or 2 * self.workers)
        refs: dict = {}
        while pending or refs:
            while pending and len(refs) < limit:
                task = pending.popleft()
                refs[self.remote.remote(task)] = task
            ready, _ = ray.wait(list(refs), num_returns=1)
            for ref in ready:
                task = refs.pop(ref)
                try:
                    row = ray.get(ref)
                except Exception as exc:          # the worker died (twice: max_retries)
                    row = _crash_row(task, f"error: the Ray task failed: {type(exc).__name__}: {exc}")
                yield task, row

    def close(self, abort: bool = False) -> None:
        if self.started_here:
            self.ray.shutdown()
            self.started_here = False


def make_engine(name: str, workers: int | None = None, address: str | None = None):
    if name == "ray":
        return RayEngine(workers, address)
    if address:
        raise ValueError("--address is an option of --engine ray")
    return LocalEngine(workers)
