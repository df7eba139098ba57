"""bringup's summary of a run: what the nodes reported, the faults, the bag and its analysis."""
from __future__ import annotations

from pathlib import Path

from humanoid_gait.bag.rows import read_run
from humanoid_gait.model.phases import PHASES
from humanoid_gait.nodes.contract import CONTROLLER, PLANT, RECORDER, STAGE_NODES, VISUALIZER
from humanoid_gait.nodes.parameters import NODE_PARAMETERS
from humanoid_gait.realtime import describe
from humanoid_gait.runner.metrics import contact_lines, run_summary


def summarise(plan, sup, wall: float) -> dict:
    """The summary of a run: `plan` a RunPlan, `sup` the Supervisor that ran it, `wall` its wall s."""
    plant = sup.reports.get(PLANT, {})
    published: dict[str, int] = {}
    for name in (*STAGE_NODES, VISUALIZER):
        published.update(sup.reports.get(name, {}).get("published", {}))
    recorder = sup.reports.get(RECORDER, {})
    controller = sup.reports.get(CONTROLLER, {})
    failure = sup.failure or (walk_shortfall(plan, plant, sup.stop_requested) if plant else "")
    summary = {
        "run_name": plan.run_name, "mode": "composed" if plan.composed else "processes",
        "domain_id": plan.domain_id, "ok": not failure and bool(plant), "failure": failure,
        "stop_reason": plant.get("stop_reason", sup.stop_requested),
        "ticks": plant.get("ticks", 0), "t_end": plant.get("t_end", 0.0), "cycles": plant.get("cycles", 0),
        "phases": [PHASES[p] for p, _ in plant.get("phase_runs", [])],
        "phase_runs": plant.get("phase_runs", []),
        "loop_wall_s": plant.get("wall_s", 0.0), "ticks_per_s": plant.get("ticks_per_s", 0.0),
        "real_time_factor": (plant.get("t_end", 0.0) / plant["wall_s"]) if plant.get("wall_s") else 0.0,
        "real_time": plant.get("real_time", False), "deadline_misses": plant.get("deadline_misses", 0),
        "start_lateness_s": plant.get("start_lateness_s"), "first_tick_s": plant.get("first_tick_s"),
        "wall_s": wall, "published": published,
        "ready_s": sup.ready_s,
        "nice": {n: r.get("nice") for n, r in sup.reports.items()},     # each node's process niceness
        "sched": {n: r.get("sched") for n, r in sup.reports.items()},   # and scheduling policy
        "rt_tuning": sup.rt_tuning or None,
        "pids": {name: proc.pid for name, proc in sup.children.items()},
        "exit_codes": {name: proc.returncode for name, proc in sup.children.items()},
        "lockstep_errors": {n: r.get("lockstep_errors", []) for n, r in sup.reports.items() if r.get("lockstep_errors")},
        "bag": recorder.get("bag") or (str(plan.bag_path) if plan.bag_path.exists() else None),
        "bag_bytes": recorder.get("bag_bytes"), "recorded": recorder.get("recorded"),
        "missing": recorder.get("missing"), "compression": recorder.get("compression"),
        "controller": controller.get("controller"), "controller_spec": controller.get("controller_spec"),
        "visualizer": plan.visualize, "visualizer_report": sup.reports.get(VISUALIZER),
        "live_url": getattr(sup, "live_url", None),
        "live_forwarded": dict(sup.live.counts) if sup.live is not None else None,
        # rejected inputs per node and topic, faults seen, dead/hung nodes,
        # in the plan's node order (plant first), not the order the reports happened to arrive in
        "rejected": {n: sup.reports[n]["rejected"] for n in report_order(plan, sup) if sup.reports[n].get("rejected")},
        "rejections": {n: sup.reports[n]["rejections"] for n in report_order(plan, sup)
                       if sup.reports[n].get("rejections")},
        **sup.faults.summary(),
        "bag_part": str(plan.bag_path) + ".part" if Path(str(plan.bag_path) + ".part").exists() else None,
    }
    if summary["bag"] and Path(summary["bag"]).exists():
        try:
            run = read_run(summary["bag"])
            summary["analysis"] = run_summary(run.rows, run.model.params.weight)
        except Exception as error:          # the summary must not hide the run's own result
            summary["analysis"] = {"error": repr(error)}
    return summary


def walk_shortfall(plan, plant: dict, stop_requested: str = "") -> str:
    """Why a run the plant ended itself did not do what was asked ("" if it did): asked for N gait
    cycles it must have walked N (a stall, e.g. a body that never completes a step, walked fewer);
    asked for S seconds (`--cycles 0 --seconds S`) the time must have run; a tick limit reached or a
    stop asked for (a signal) is what the user wanted."""
    asked = plan.parameters.get(PLANT, {})
    cycles, seconds = int(asked.get("cycles", NODE_PARAMETERS["cycles"])), float(asked.get("seconds", 0.0))
    max_ticks = int(asked.get("max_ticks", 0))
    reason = str(plant.get("stop_reason", ""))
    if (stop_requested and reason == stop_requested) or (max_ticks and plant.get("ticks", 0) >= max_ticks):
        return ""
    if seconds > 0 and plant.get("t_end", 0.0) >= seconds - 1e-9:      # the plant's duration rule
        return ""
    walked = int(plant.get("cycles", 0))
    if cycles > 0 and walked < cycles:
        return f"walked {walked} of {cycles} gait cycles ({reason or 'no reason given'})"
    if cycles == 0 and seconds > 0:
        return f"ran {plant.get('t_end', 0.0):.2f} of {seconds:g} s ({reason or 'no reason given'})"
    return ""


def report_order(plan, sup) -> list[str]:
    """The nodes that reported, in the plan's order (then any other reporter)."""
    names = [n for n in plan.node_names if n in sup.reports]
    return names + [n for n in sup.reports if n not in names]


def print_summary(s: dict) -> None:
    a = s.get("analysis") or {}
    lines = [
        f"run {s['run_name']} ({s['mode']}): {'ok' if s['ok'] else 'FAILED: ' + s['failure']}",
        f"  stopped: {s['stop_reason']}; {s['ticks']} ticks, t = {s['t_end']:.2f} s, {s['cycles']} gait cycles",
        f"  phases: {' '.join(s['phases'])}",
    ]
    if s.get("controller"):
        lines.append(f"  controller: {s['controller']} (spec {s.get('controller_spec')!r})")
    if "distance_m" in a:
        lines.append(f"  distance {a['distance_m']:.3f} m, speed {a['speed_m_s']:.3f} m/s (O1, x)")
    if "peak_torque_Nm" in a:
        peak = a["peak_torque_Nm"]
        lines.append("  peak |torque| N m: " + ", ".join(f"{k} {v:.1f}" for k, v in peak.items()))
    if "tracking_rms_m" in a:
        lines.append("  tracking RMS mm: " + ", ".join(f"{k} {1e3 * v:.2f}" for k, v in a["tracking_rms_m"].items()))
    if "contact" in a:
        lines.append("  contact: " + contact_lines(a["contact"]).replace("\n", "\n  "))
    lines.append(f"  wall {s['wall_s']:.2f} s (loop {s['loop_wall_s']:.2f} s), {s['ticks_per_s']:.0f} ticks/s, "
                 f"real-time factor {s['real_time_factor']:.2f}"
                 + (f", deadline misses {s['deadline_misses']}" if s["real_time"] else ""))
    late = s.get("start_lateness_s") or {}
    if s["real_time"] and late.get("n"):
        lines.append(f"  tick start lateness at the plant: p50 {1e3 * late['median']:.3f} ms, "
                     f"p99 {1e3 * late['p99']:.3f} ms, max {1e3 * late['max']:.3f} ms")
    if s.get("rt_tuning"):
        lines.append(f"  real-time tuning: {describe(s['rt_tuning'])}")
    if s.get("rejected"):
        lines.append("  rejected input messages: " + "; ".join(
            f"{node} {sum(by_topic.values())} ({', '.join(f'{t} {n}' for t, n in by_topic.items())})"
            for node, by_topic in s["rejected"].items()))
    if s.get("lost"):
        lines.append(f"  ended (dead or hung): {', '.join(s['lost'])}")
    if s.get("bag_part"):
        lines.append(f"  bag not finalised: {s['bag_part']} (the recorder did not finish; "
                     f"humanoid_gait.bag.reader reads what it holds)")
    if s.get("bag"):
        total = sum((s.get("recorded") or {}).values())
        lines.append(f"  bag {s['bag']} ({s.get('bag_bytes') or 0} bytes, {total} messages, "
                     f"{s.get('compression')}); missing: {s.get('missing') or 'none'}")
    print("\n".join(lines), flush=True)
