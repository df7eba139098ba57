"""The ros and realtime sections: which runs, in which order, and the figures kept from them."""
from __future__ import annotations

import resource
from pathlib import Path

from .common import finite, say
from .graph_runs import RosBench, graph_run_tuning


def run_ros_sections(opts, sections, work: Path, res: dict, tick_period: float) -> None:
    """The ros and realtime sections and the footprint from their runs, into `res`."""
    rb = RosBench(opts, work, tick_period)
    runs: list[dict] = []
    if "ros" in sections:
        res["ros"] = lockstep_section(opts, rb, runs, int(round(opts.ros_seconds / tick_period)))
    rt = realtime_section(opts, rb, res) if "realtime" in sections else None
    res["footprint"] = footprint(runs + [r for r in (rt, res.get("realtime_composed")) if r], runs, rt)


def lockstep_section(opts, rb: RosBench, runs: list, ticks: int) -> dict:
    """The graph and the empty pipelines, processes and composed, untuned and (where permitted)
    tuned; the best of `opts.repeats` runs of each. Every run is appended to `runs`."""
    problems: list[str] = []
    _, _, tuning = graph_run_tuning()
    can_tune = bool(tuning["fifo_priority"] or tuning["wakeup_latency_us"] == 0)
    for rep in range(opts.repeats):
        for composed in (False, True):
            mode = "composed" if composed else "processes"
            say(f"ros: empty pipeline, {mode}, {ticks} ticks (run {rep + 1}/{opts.repeats})")
            empty = (lambda c=composed, m=mode: rb.run_empty(f"empty-{m}", composed=c, ticks=ticks))
            typed = (lambda c=composed, m=mode: rb.run_empty(f"empty_typed-{m}", composed=c, ticks=ticks,
                                                             typed=True))
            tuned = [] if not can_tune else [
                lambda c=composed, m=mode: rb.run_empty(f"empty_tuned-{m}", composed=c, ticks=ticks, tuned=True),
                lambda c=composed, m=mode: rb.run_empty(f"empty_typed_tuned-{m}", composed=c, ticks=ticks,
                                                        typed=True, tuned=True),
                lambda c=composed, m=mode: rb.run_graph(f"graph_tuned-{m}", composed=c, seconds=opts.ros_seconds,
                                                        viz=opts.viz, tuned=True)]
            say(f"ros: graph, {mode}, {opts.ros_seconds:g} s (run {rep + 1}/{opts.repeats})")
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
                        say(f"  {r['run']}: {r.get('ticks_per_s', 0):.0f} ticks/s")
                        break
                    problems.append(f"{r['run']}: {r.get('message', 'failed')}"[:600])
                    say(f"  {r['run']} failed{' (measuring again)' if attempt == 0 else ''}: "
                        f"{r.get('message', '')[:300]}")
    if not opts.viz:
        say(f"ros: graph as bringup runs it by default (with the visualizer), processes, {opts.ros_seconds:g} s")
        runs.append(rb.run_graph("graph-viz-processes", composed=False, seconds=opts.ros_seconds, viz=True))
        r = runs[-1]
        if r["status"] != "ok":
            problems.append(f"{r['run']}: {r.get('message', 'failed')}"[:600])
        else:
            say(f"  {r['run']}: {r.get('ticks_per_s', 0):.0f} ticks/s")
    best = {"graph": {}, "empty": {}, "empty_typed": {}, "graph_tuned": {}, "empty_tuned": {},
            "empty_typed_tuned": {}}
    for kind in best:
        for mode in ("processes", "composed"):
            ok = [r for r in runs if r["label"] == f"{kind}-{mode}" and r["status"] == "ok"
                  and finite(r.get("ticks_per_s"))]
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
    viz_run = next((r for r in runs if r["label"] == "graph-viz-processes" and r["status"] == "ok"), None)
    return {"status": "ok" if all(ratio.values()) else "failed", "executor": opts.executor,
            "visualizer": opts.viz,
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


def realtime_section(opts, rb: RosBench, res: dict) -> dict:
    """The graph paced in real time with its probes (processes, and composed if asked), and the
    delivery floor; into `res`. Returns the processes run."""
    say(f"realtime: graph paced at 100 Hz for {opts.rt_seconds:g} s, with a /clock probe")
    rt = rb.run_graph("graph-realtime", composed=False, seconds=opts.rt_seconds, real_time=True, probe=True,
                      viz=opts.viz)
    if rt["status"] != "ok":
        say(f"  realtime run failed: {rt.get('message', '')[:300]}")
    res["realtime"] = rt
    if opts.rt_composed:
        say(f"realtime: the same, --composed, {opts.rt_seconds:g} s")
        rtc = rb.run_graph("graph-realtime-composed", composed=True, seconds=opts.rt_seconds, real_time=True,
                           probe=True, viz=opts.viz)
        if rtc["status"] != "ok":
            say(f"  realtime composed run failed: {rtc.get('message', '')[:300]}")
        res["realtime_composed"] = rtc
    say(f"realtime: the delivery floor, one /clock publisher and the probe, {opts.rt_seconds:g} s")
    floor = rb.run_delivery_floor("delivery-floor", opts.rt_seconds)
    if floor["status"] != "ok":
        say(f"  delivery floor run failed: {floor.get('message', '')[:300]}")
    res["realtime_delivery_floor"] = floor
    return rt


def footprint(all_runs: list, runs: list, rt: dict | None) -> dict:
    """Peak RSS per node, bag bytes per simulated second and start-up times, from every run."""
    fp: dict = {"peak_rss_bytes": {}, "composed_peak_rss_bytes": {}, "notes": []}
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
    return fp
