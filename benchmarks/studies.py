"""The studies benchmark: trial throughput of `sweep` with 1 worker and with all, and the engine's
overhead per trial against the bare runner (a hand-written loop over humanoid_gait.sim).

    humanoid-gait bench studies [--trials N] [--cycles C] [--workers W] [--no-ray] [--output FILE]
    python -m benchmarks.studies ...

Every figure comes from one run, as ratios of wall times measured back to back on the same trials:
  bare             load_config + Simulation(cfg).run(cycles) in this process, per trial
  trial            study.trial.run_task in this process (the same plus the study's metrics and row)
  local/ray 1      a sweep's trials through the engine with one warm worker (results written as sweep
                   does: part files and the journal), per trial
  local/ray all    the same with every worker; speed-up = (1-worker wall) / (all-worker wall)
  overhead         (engine 1-worker per trial - bare per trial) / bare per trial
  overhead, fastest  the fastest of the trials' round trips through a warm 1-worker engine (one in
                   flight) against the fastest bare trial: the least disturbed by other load
  CPU overhead     the same in CPU seconds (the command's process + the worker's per trial): the
                   figure that holds on a loaded machine, where wall ratios measure the other load
The workers are started and warmed before the timing (their start-up is printed apart).
Targets (printed, never asserted): speed-up >= 1.8 with 2 workers; overhead <= 5 % per 2-cycle trial.
"""
from __future__ import annotations

import argparse
import io
import json
import os
import sys
import tempfile
import time
from pathlib import Path

TARGET_SPEEDUP_2 = 1.8
TARGET_OVERHEAD = 0.05


def _study(cycles: int, trials: int):
    from humanoid_gait.study.spec import study_from_dict
    masses = [50.0 + 40.0 * i / max(trials - 1, 1) for i in range(trials)]
    return study_from_dict({"name": "bench-studies", "parameters": {"walker.mass": {"values": masses}},
                            "seed": 1, "run": {"cycles": cycles}})


def bare(study) -> tuple[float, float]:
    """(wall s, CPU s) per trial of a hand-written loop over the runner."""
    from humanoid_gait.config import load_config
    from humanoid_gait.sim import Simulation
    trials = study.trials()
    t0, c0 = time.perf_counter(), time.process_time()
    each = []
    for t in trials:
        t1 = time.perf_counter()
        cfg = load_config(study.walker_config, study.overrides_for(t.params))
        rec = Simulation(cfg).run(**study.run_length())
        assert rec.status == "ok", rec.message
        each.append(time.perf_counter() - t1)
    BARE_EACH[:] = each
    return (time.perf_counter() - t0) / len(trials), (time.process_time() - c0) / len(trials)


BARE_EACH: list = []        # the last bare() call's wall s of each trial


def round_trips(study, engine_name: str) -> list:
    """Wall s of each trial through a warm 1-worker engine, one trial in flight at a time (submit to
    row written): its fastest against the bare runner's fastest is the overhead least disturbed by
    other load on the machine."""
    from humanoid_gait.study.engines import make_engine
    from humanoid_gait.study.progress import StudyProgress
    from humanoid_gait.study.store import ResultStore
    from humanoid_gait.study.sweep import study_tasks
    trials = study.trials()
    engine = make_engine(engine_name, 1)
    engine.start()
    warm = study_tasks(study, trials[:1])
    warm[0]["trial"] = dict(warm[0]["trial"], trial=10_000)
    list(engine.run(warm))
    out = []
    with tempfile.TemporaryDirectory(prefix="bench-studies-") as tmp:
        store = ResultStore(Path(tmp) / "r", study, fresh=True)
        progress = StudyProgress(len(trials), 0, "bench", stream=io.StringIO())
        for task in study_tasks(study, trials):
            t0 = time.perf_counter()
            for _task, row in engine.run([task], in_flight=1):
                store.write(row)
                progress.update(row)
            out.append(time.perf_counter() - t0)
        store.close()
    engine.close()
    return out


def in_process(study) -> tuple[float, float]:
    from humanoid_gait.study.sweep import study_tasks
    from humanoid_gait.study.trial import run_task
    tasks = study_tasks(study, study.trials())
    t0, c0 = time.perf_counter(), time.process_time()
    for task in tasks:
        assert run_task(task)["status"] == "ok"
    return (time.perf_counter() - t0) / len(tasks), (time.process_time() - c0) / len(tasks)


def through_engine(study, engine_name: str, workers: int, address=None) -> dict:
    """{'start_s', 'per_trial_s'}: the engine started and warmed (one trial per worker), then the
    study's trials through it as sweep runs them."""
    from humanoid_gait.study.engines import make_engine
    from humanoid_gait.study.progress import StudyProgress
    from humanoid_gait.study.store import ResultStore
    from humanoid_gait.study.sweep import run_tasks, study_tasks
    trials = study.trials()
    engine = make_engine(engine_name, workers, address)
    t0 = time.perf_counter()
    engine.start()
    warm = study_tasks(study, trials[:1]) * (2 * engine.workers)
    for i, task in enumerate(warm):
        task["trial"] = dict(task["trial"], trial=10_000 + i)
    list(engine.run(warm))
    start = time.perf_counter() - t0
    with tempfile.TemporaryDirectory(prefix="bench-studies-") as tmp:
        store = ResultStore(Path(tmp) / "r", study, fresh=True)
        progress = StudyProgress(len(trials), 0, "bench", stream=io.StringIO())
        t0, c0 = time.perf_counter(), time.process_time()
        rows = list(run_tasks(engine, study_tasks(study, trials), store, progress))
        wall, parent_cpu = time.perf_counter() - t0, time.process_time() - c0
        store.close()
    engine.close()
    bad = [r for r in rows if r["status"] != "ok"]
    assert not bad, bad[0]["reason"]
    worker_cpu = sum(r["cpu_time_s"] for r in rows)
    return {"start_s": start, "per_trial_s": wall / len(trials), "workers": engine.workers,
            "cpu_per_trial_s": (parent_cpu + worker_cpu) / len(trials), "parent_cpu_per_trial_s": parent_cpu / len(trials)}


def run(opts) -> dict:
    from humanoid_gait.study.engines import available_cpus
    from humanoid_gait.study.trial import worker_setup
    worker_setup()
    study = _study(opts.cycles, opts.trials)
    workers = opts.workers or available_cpus()
    res = {"trials": opts.trials, "cycles": opts.cycles, "workers": workers, "cpus": available_cpus(),
           "load_average_at_start": list(os.getloadavg())}
    bare(_study(opts.cycles, 2))                          # the first build of each stage in this process
    res["bare_s"], res["bare_cpu_s"] = bare(study)
    res["trial_in_process_s"], res["trial_in_process_cpu_s"] = in_process(study)
    engines = ["local"] + ([] if opts.no_ray else ["ray"])
    for name in engines:
        one = through_engine(study, name, 1)
        many = through_engine(study, name, workers)
        res[name] = {"one": one, "all": many, "speedup": one["per_trial_s"] / many["per_trial_s"],
                     "overhead": one["per_trial_s"] / res["bare_s"] - 1.0,
                     "cpu_overhead": one["cpu_per_trial_s"] / res["bare_cpu_s"] - 1.0,
                     "throughput_one_per_s": 1.0 / one["per_trial_s"],
                     "throughput_all_per_s": 1.0 / many["per_trial_s"]}
        res["bare_each_s"] = list(BARE_EACH)
        bare(study)
        trips = round_trips(study, name)
        res[name]["round_trip_min_s"] = min(trips)
        res[name]["bare_min_s"] = min(BARE_EACH)
        res[name]["overhead_min"] = min(trips) / min(BARE_EACH) - 1.0
    res["load_average_at_end"] = list(os.getloadavg())
    return res


def render(res: dict) -> str:
    lines = [f"studies: {res['trials']} trials of {res['cycles']} gait cycles, {res['workers']} workers "
             f"({res['cpus']} CPUs), load average at start {res['load_average_at_start'][0]:.2f}, "
             f"at end {res['load_average_at_end'][0]:.2f}",
             f"  bare runner             {1e3 * res['bare_s']:8.1f} ms/trial wall, {1e3 * res['bare_cpu_s']:.1f} ms CPU",
             f"  trial in-process        {1e3 * res['trial_in_process_s']:8.1f} ms/trial wall, "
             f"{1e3 * res['trial_in_process_cpu_s']:.1f} ms CPU "
             f"(CPU +{100 * (res['trial_in_process_cpu_s'] / res['bare_cpu_s'] - 1):.1f} %: the study's metrics and row)"]
    for name in ("local", "ray"):
        if name not in res:
            continue
        e = res[name]
        sp_ok = "PASS" if e["speedup"] >= TARGET_SPEEDUP_2 or res["workers"] < 2 else "MISS"
        ov_ok = "PASS" if e["overhead"] <= TARGET_OVERHEAD else "MISS"
        lines += [f"  {name:5s} 1 worker          {1e3 * e['one']['per_trial_s']:8.1f} ms/trial, "
                  f"{e['throughput_one_per_s']:.2f} trials/s (start + warm-up {e['one']['start_s']:.1f} s)",
                  f"  {name:5s} {e['all']['workers']} workers         {1e3 * e['all']['per_trial_s']:8.1f} ms/trial, "
                  f"{e['throughput_all_per_s']:.2f} trials/s (start + warm-up {e['all']['start_s']:.1f} s)",
                  f"  {name:5s} speed-up          {e['speedup']:8.2f} x   (target >= {TARGET_SPEEDUP_2} with 2) {sp_ok}",
                  f"  {name:5s} overhead          {100 * e['overhead']:8.1f} %   (target <= "
                  f"{100 * TARGET_OVERHEAD:.0f} % per trial vs bare, wall) {ov_ok}",
                  f"  {name:5s} overhead, fastest {100 * e['overhead_min']:8.1f} %   (fastest round trip "
                  f"{1e3 * e['round_trip_min_s']:.1f} ms vs fastest bare trial {1e3 * e['bare_min_s']:.1f} ms) "
                  + ("PASS" if e["overhead_min"] <= TARGET_OVERHEAD else "MISS"),
                  f"  {name:5s} CPU overhead      {100 * e['cpu_overhead']:8.1f} %   (CPU s of the command and its "
                  f"worker per trial vs bare; {1e3 * e['one']['parent_cpu_per_trial_s']:.1f} ms in the command)"]
    return "\n".join(lines)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="humanoid-gait bench studies", description=__doc__.split("\n\n")[0])
    p.add_argument("--trials", type=int, default=16, help="trials per measurement (default 16)")
    p.add_argument("--cycles", type=int, default=2, help="gait cycles per trial (default 2)")
    p.add_argument("--workers", type=int, default=None, help="'all workers' (default: the CPUs available)")
    p.add_argument("--no-ray", action="store_true", help="only the local pool")
    p.add_argument("--output", "-o", default=None, help="also write the figures as JSON here")
    return p


def main(argv: list[str] | None = None) -> int:
    opts = build_parser().parse_args(argv)
    res = run(opts)
    print(render(res))
    if opts.output:
        Path(opts.output).write_text(json.dumps(res, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
