"""The ROS runs of the bench: the graph (bringup, processes or composed, lockstep or real time, with
/clock probes), the empty pipeline (benchmarks.empty_pipeline) and the real-time delivery floor
(benchmarks.clock), each in its own ROS domain; their figures from the summaries and probes."""
from __future__ import annotations

import contextlib
import importlib.util
import io
import json
import os
import re
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

from humanoid_gait import realtime
from humanoid_gait.realtime import DEFAULT_PRIORITY as DEFAULT_RT_PRIORITY
from humanoid_gait.run_plan import build_parser as bringup_parser

from .common import NS_PER_S, REPO, stats
from .processes import (CLOCK_MODULE, EMPTY_PIPELINE_MODULE, PROBE_READY, ProcessTree, end, fifo_env,
                        pick_domain_id, ros_environment, tail, wait_all)


def bringup_arguments(domain: int, seconds: float, work: Path, name: str, summary: Path, startup_timeout: float,
                      *, composed: bool, real_time: bool, tuned: bool, viz: bool,
                      walker_config: str | None) -> list[str]:
    """bringup's command line for one run of the bench."""
    args = ["--domain-id", str(domain), "--seconds", f"{seconds:g}", "--bag-dir", str(work), "--run-name", name,
            "--summary-json", str(summary), "--startup-timeout", f"{startup_timeout:g}",
            "--on-intrusion", "warn"]          # the /clock probe is a foreign subscriber on purpose
    if composed:
        args.append("--composed")
    if real_time:
        args.append("--real-time")
    elif tuned:
        args.append("--rt-tuning")
    if not viz:
        args.append("--no-viz")
    if walker_config:
        args += ["--walker-config", walker_config]
    return args


def bringup_available() -> tuple[bool, str]:
    """Whether the ROS sections can run: rclpy is there and bringup's parser takes every command line
    the bench gives it."""
    if importlib.util.find_spec("rclpy") is None:
        return False, "rclpy is not installed"
    parser = bringup_parser()
    for real_time, tuned, composed in ((False, False, False), (False, True, True), (True, False, False)):
        args = bringup_arguments(0, 1.0, Path("bench"), "bench", Path("bench.json"), 60.0, composed=composed,
                                 real_time=real_time, tuned=tuned, viz=False, walker_config="walker.yaml")
        errors = io.StringIO()
        try:
            with contextlib.redirect_stderr(errors):
                parser.parse_args(args)
        except SystemExit:
            return False, f"bringup does not take {' '.join(args)}: {errors.getvalue().strip()[-300:]}"
    return True, ""


class RosBench:
    """The ROS runs of one bench: each in a ROS domain of its own, its logs and results in `work`."""

    def __init__(self, opts, work: Path, tick_period: float):
        self.opts = opts
        self.work = work
        self.dt = tick_period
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
            pp = subprocess.Popen([sys.executable, "-m", CLOCK_MODULE, "probe", str(probe_path),
                                   "--timeout", f"{budget:g}"], env=fifo_env(env, fifo), cwd=REPO,
                                  stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        limit = time.monotonic() + 60.0
        while PROBE_READY.encode() not in (probe_log.read_bytes() if probe_log.exists() else b""):
            if pp.poll() is not None or time.monotonic() > limit:
                end([pp], ProcessTree([pp.pid]))
                return None, f"the /clock probe did not start: {tail(probe_log)}"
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
                pub = subprocess.Popen([sys.executable, "-m", CLOCK_MODULE, "publisher", f"{seconds:g}",
                                        "--tick-period", repr(self.dt), "--result", str(out)],
                                       env=fifo_env(env, fifo), cwd=REPO,
                                       stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
            tree = ProcessTree([pub.pid, pp.pid])
            finished = wait_all([pub, pp], tree, launch + budget)
            result["leftovers_killed"] = [] if finished else end([pub, pp], tree)
        finally:
            if latency_fd is not None:
                os.close(latency_fd)
        if finished and pub.returncode == 0 and probe_path.exists() and out.exists():
            result.update(probe_figures(json.loads(probe_path.read_text()), launch, self.dt))
            result["start_lateness_s"] = json.loads(out.read_text()).get("start_lateness_s")
            result["status"] = "ok" if "jitter_s" in result else "failed"
        if result["status"] != "ok":
            result.setdefault("message", f"publisher exit {pub.returncode}: {tail(log_path, 400)}")
        return result

    def run_graph(self, label: str, *, composed: bool, seconds: float, real_time: bool = False,
                  probe: bool = False, viz: bool = False, tuned: bool = False) -> dict:
        """One bringup run. `viz` False: without the visualizer node (the six nodes of the empty
        pipeline)."""
        name = self._name(label)
        domain = pick_domain_id()
        env = ros_environment(domain, self.opts.executor)
        summary_path = self.work / f"{name}.summary.json"
        log_path = self.work / f"{name}.bringup.log"
        cmd = [sys.executable, "-m", "humanoid_gait.bringup"] + bringup_arguments(
            domain, seconds, self.work, name, summary_path, self.opts.startup_timeout, composed=composed,
            real_time=real_time, tuned=tuned, viz=viz, walker_config=self.opts.walker_config)
        result = {"label": label, "run": name, "mode": "composed" if composed else "processes",
                  "real_time": real_time, "domain_id": domain, "sim_s_requested": seconds,
                  "visualizer": viz,
                  "executor": self.opts.executor, "status": "failed"}
        procs: list[subprocess.Popen] = []
        probe_path = self.work / f"{name}.probe.json"
        ticks = seconds / self.dt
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
                    end(procs, ProcessTree([q.pid for q in procs]))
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
        finished = wait_all([proc], tree, launch + budget)
        wall = time.monotonic() - launch
        killed = []
        if not finished:
            result["message"] = f"bringup did not finish within {budget:.0f} s (see {log_path})"
            killed = end(procs, tree)
        else:
            if probe:                    # the probe ends by itself on the plant's report
                if not wait_all(procs, tree, time.monotonic() + 15.0):
                    killed += end(procs, tree)
            killed += tree.kill_alive()  # node processes left behind by bringup
        result["leftovers_killed"] = killed
        result["wall_s"] = wall
        result["peak_rss_bytes"] = tree.peak_rss_bytes()
        result["rusage_children_maxrss_bytes"] = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss * 1024.0
        output = tail(log_path, 100_000)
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
                    "real_time_factor", "deadline_misses", "start_lateness_s", "first_tick_s", "bag_bytes",
                    "recorded", "missing", "compression", "rt_tuning", "sched", "lockstep_errors", "exit_codes"):
            result[key] = summary.get(key)
        if summary.get("ready_s"):
            result["ready_after_s"] = max(summary["ready_s"].values())
        if summary.get("bag_bytes") and summary.get("t_end"):
            result["bag_bytes_per_sim_s"] = summary["bag_bytes"] / summary["t_end"]
        if probe and probe_path.exists():
            result.update(probe_figures(json.loads(probe_path.read_text()), launch, self.dt))
        if probe and fifo and loop_probe_path.exists():
            loop = probe_figures(json.loads(loop_probe_path.read_text()), launch, self.dt)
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
        # the floor's roles come from the topic table, which loads rclpy: only here, so that the
        # core sections run without it
        from .empty_pipeline import EMPTY_ROLES, PLANT, RECORDER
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
                    [sys.executable, "-m", EMPTY_PIPELINE_MODULE, role, "--ticks", str(ticks),
                     "--tick-period", repr(self.dt), "--result", str(paths[role]),
                     "--startup-timeout", f"{self.opts.startup_timeout:g}"] + (["--typed"] if typed else []),
                    env=fifo_env(env, fifo if role != RECORDER else 0), cwd=REPO, stdin=subprocess.DEVNULL,
                    stdout=log, stderr=subprocess.STDOUT))
        tree = ProcessTree([p.pid for p in procs])
        budget = self.opts.startup_timeout + ticks / 20.0 + 30.0
        try:
            finished = wait_all(procs, tree, launch + budget)
        finally:
            if latency_fd is not None:
                os.close(latency_fd)
        result["wall_s"] = time.monotonic() - launch
        result["leftovers_killed"] = [] if finished else end(procs, tree)
        result["peak_rss_bytes"] = tree.peak_rss_bytes()
        merged: dict = {}
        for role, path in paths.items():
            if path.exists():
                merged.update(json.loads(path.read_text()).get("roles", {}))
        plant, recorder = merged.get(PLANT, {}), merged.get(RECORDER, {})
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
            logs = "; ".join(tail(self.work / f"{name}.{r}.log", 400) for r in roles)
            result["message"] = "; ".join(failures) + (f" | logs: {logs}" if logs.strip() else "")
        else:
            result["status"] = "ok"
        return result


def graph_run_tuning(keep_latency: bool = False):
    """What a default `bringup --real-time` here applies (humanoid_gait.realtime.tune at the
    default priority), so the probes, the delivery floor and the tuned empty pipelines mirror it:
    (the wake-up latency request's fd if `keep_latency` and held, else None, SCHED_FIFO priority or
    0, the tuning dict)."""
    fd, tuning = realtime.tune(DEFAULT_RT_PRIORITY)
    if fd is not None and not keep_latency:
        os.close(fd)
        fd = None
    return fd, tuning["fifo_priority"], tuning


def probe_figures(probe: dict, launch: float, tick_period: float) -> dict:
    """Start-up and jitter from the /clock arrivals [(stamp_ns, monotonic_s)]."""
    out = {}
    arrivals = probe.get("clock") or []
    if not arrivals:
        return {"probe_note": "the probe received no /clock message"}
    period_ns = int(round(tick_period * NS_PER_S))
    ticks = np.array([s // period_ns for s, _ in arrivals], dtype=float)
    at = np.array([a for _, a in arrivals], dtype=float)
    first_tick = int(ticks[0])
    out["probe_first_tick_seen"] = first_tick
    out["startup_to_first_tick_s"] = float(at[0] - first_tick * tick_period - launch)
    if first_tick:
        out["probe_note"] = (f"the probe missed ticks 0..{first_tick - 1}; start-up extrapolated at "
                             f"{tick_period * 1e3:g} ms per tick")
    # tick jitter: |interval between consecutive tick starts - tick period|
    consecutive = np.diff(ticks) == 1
    out["jitter_s"] = stats(np.abs(np.diff(at)[consecutive] - tick_period))
    # lag behind the ideal tick grid (offset: the earliest tick); it only grows when beats are lost
    late = at - ticks * tick_period
    late -= late.min()
    out["lag_s"] = stats(late)
    out["final_lag_s"] = float(late[-1])
    out["probe_ticks"] = int(ticks.size)
    return out
