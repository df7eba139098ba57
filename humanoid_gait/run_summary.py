"""bringup's summary of a run: what the nodes reported, the faults, the bag and its analysis."""
from __future__ import annotations

from pathlib import Path

from humanoid_gait import topics as T
from humanoid_gait.bag.reader import BagError, open_bag, raw_messages, summary_counts
from humanoid_gait.bag.rows import read_run
from humanoid_gait.model.phases import PHASES
from humanoid_gait.nodes.contract import CONTROLLER, PLANT, RECORDER, STAGE_NODES, TORQUE, VISUALIZER
from humanoid_gait.nodes.parameters import NODE_PARAMETERS, core_config_of
from humanoid_gait.realtime import describe
from humanoid_gait.runner.metrics import contact_lines, run_summary


def bag_counts(path) -> dict[str, int] | None:
    """Messages per topic in the bag file (its summary, else a scan of what is readable); None when
    there is no readable bag."""
    if path is None or not Path(path).is_file():
        return None
    counts = summary_counts(path)
    if counts is not None:
        return counts
    try:
        return dict(open_bag(path).counts)
    except (BagError, OSError):
        return None


def recorded_loss(published: dict[str, int], recorded: dict[str, int] | None) -> dict[str, int]:
    """Messages lost per topic: what the reporting publishers published minus what the bag holds, for
    every topic the bag records (a channel of the file); {} without a bag."""
    if recorded is None:
        return {}
    return {t: n - recorded.get(t, 0) for t, n in sorted(published.items())
            if t in recorded and n > recorded.get(t, 0)}


def loss_line(lost: dict[str, int]) -> str:
    return f"LOST {sum(lost.values())} messages on {len(lost)} topics"


def ticks_in_bag(path, tick_period_ns: int) -> int | None:
    """The ticks the plant completed as the bag shows them: the last tick with results
    (/plant/joint_accel, published once per stepped tick) + 1; None without a readable bag."""
    if path is None or not Path(path).is_file():
        return None
    try:
        records, _ = raw_messages(path, topics=[T.JOINT_ACCEL.name])
    except (BagError, OSError):
        return None
    return max((r.log_time // tick_period_ns for r in records), default=-1) + 1


def tick_period_ns(plan) -> int:
    return int(round(core_config_of(plan.parameters[PLANT])["simulation"]["dt"] * 1e9))


def summarise(plan, sup, wall: float) -> dict:
    """The summary of a run: `plan` a RunPlan, `sup` the Supervisor that ran it, `wall` its wall s."""
    plant = sup.reports.get(PLANT, {})
    published: dict[str, int] = {}
    for name in (*STAGE_NODES, VISUALIZER):
        published.update(sup.reports.get(name, {}).get("published", {}))
    recorder = sup.reports.get(RECORDER, {})
    controller = sup.reports.get(CONTROLLER, {})
    part = Path(str(plan.bag_path) + ".part")
    bag_file = recorder.get("bag") or (str(plan.bag_path) if plan.bag_path.exists() else None)
    readable = bag_file or (str(part) if part.exists() else None)
    lost_by_topic = recorded_loss(published, bag_counts(readable)) if plan.record else {}
    failure = sup.failure or (walk_shortfall(plan, plant, sup.stop_requested) if plant else "")
    pause = max(recorder.get("paused_s") or [0.0])
    lease = recorder.get("lease_s")
    if lease and pause > lease:
        # beyond the DDS lease the publishers dropped the recorder as a reader: the run fails on purpose
        failure = failure or (f"recorder: did not run for {pause:.1f} s, beyond the {lease:g} s DDS lease "
                              f"(its subscriptions were dropped): {loss_line(lost_by_topic)}")
    if lost_by_topic:
        failure = failure or loss_line(lost_by_topic)
    ticks, ticks_from = plant.get("ticks", 0), "plant"
    if not plant:
        # the plant died: the ticks that ran, as the bag shows them (else the torque stage's count)
        from_bag = ticks_in_bag(readable, tick_period_ns(plan)) if plan.record else None
        if from_bag is not None:
            ticks, ticks_from = from_bag, "bag"
        else:
            ticks, ticks_from = int(sup.reports.get(TORQUE, {}).get("ticks", 0)), TORQUE
    summary = {
        "run_name": plan.run_name, "mode": "composed" if plan.composed else "processes",
        "domain_id": plan.domain_id, "ok": not failure and bool(plant), "failure": failure,
        "stop_reason": plant.get("stop_reason", sup.stop_requested),
        "ticks": ticks, "ticks_from": ticks_from,
        "t_end": plant.get("t_end", 0.0), "cycles": plant.get("cycles", 0),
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
        "bag": bag_file,
        "bag_bytes": recorder.get("bag_bytes"), "recorded": recorder.get("recorded"),
        "missing": recorder.get("missing"), "compression": recorder.get("compression"),
        "lost_messages": sum(lost_by_topic.values()), "lost_by_topic": lost_by_topic,
        "recorder_paused_s": recorder.get("paused_s") or [], "bag_write_error": recorder.get("write_error"),
        "controller": controller.get("controller"), "controller_spec": controller.get("controller_spec"),
        "controller_switches": controller.get("switches"), "switches_refused": controller.get("switches_refused"),
        "namespace": plan.namespace, "external_controller": plan.external_controller,
        "visualizer": plan.visualize, "visualizer_report": sup.reports.get(VISUALIZER),
        "live_url": getattr(sup, "live_url", None),
        "live_forwarded": dict(sup.live.counts) if sup.live is not None else None,
        # rejected inputs per node and topic, faults seen, dead/hung nodes,
        # in the plan's node order (plant first), not the order the reports happened to arrive in
        "rejected": {n: sup.reports[n]["rejected"] for n in report_order(plan, sup) if sup.reports[n].get("rejected")},
        "rejections": {n: sup.reports[n]["rejections"] for n in report_order(plan, sup)
                       if sup.reports[n].get("rejections")},
        **sup.faults.summary(),
        # messages not of the run (unsigned, forged, replayed, malformed) each receiver ignored, per
        # kind and sender claim; foreign nodes seen on the run's topics (docs/security.md)
        "ignored": ignored_messages(plan, sup),
        **(sup.intrusions.summary() if getattr(sup, "intrusions", None) is not None
           else {"intruders": [], "on_intrusion": getattr(plan.args, "on_intrusion", "fail")}),
        "bag_part": str(part) if part.exists() else None,
    }
    if summary["bag"] and Path(summary["bag"]).exists():
        try:
            run = read_run(summary["bag"])
            summary["analysis"] = run_summary(run.rows, run.model.params.weight, run.laws)
        except Exception as error:          # the summary must not hide the run's own result
            summary["analysis"] = {"error": repr(error)}
    return summary


def ignored_messages(plan, sup) -> dict[str, dict[str, int]]:
    """receiver -> {"<topic> from <claimed sender>": n}: bringup's own, then each node's report."""
    out = {"bringup": sup.ignored.as_dict()} if getattr(sup, "ignored", None) is not None else {}
    for name in report_order(plan, sup):
        counts = sup.reports[name].get("ignored")
        if isinstance(counts, dict):
            out[name] = counts
    return {name: counts for name, counts in out.items() if counts}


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


def _largest(counts: dict[str, int], shown: int = 3) -> str:
    """The `shown` largest counts, "+k more" for the rest."""
    top = sorted(counts.items(), key=lambda kv: -kv[1])
    rest = len(top) - shown
    return ", ".join(f"{k} {n}" for k, n in top[:shown]) + (f", +{rest} more" if rest > 0 else "")


def print_summary(s: dict) -> None:
    a = s.get("analysis") or {}
    lines = [
        f"run {s['run_name']} ({s['mode']}): {'ok' if s['ok'] else 'FAILED: ' + s['failure']}",
        f"  stopped: {s['stop_reason']}; {s['ticks']} ticks, t = {s['t_end']:.2f} s, {s['cycles']} gait cycles",
        f"  phases: {' '.join(s['phases'])}",
    ]
    if s.get("controller"):
        lines.append(f"  controller: {s['controller']} (spec {s.get('controller_spec')!r})"
                     + (" in an external node" if s.get("external_controller") else ""))
    if len(s.get("controller_switches") or []) > 1:
        lines.append(f"  law switches (tick:law): {', '.join(s['controller_switches'])}")
    if s.get("switches_refused"):
        lines.append(f"  switch requests refused: {'; '.join(s['switches_refused'])}")
    for law, m in (a.get("by_law") or {}).items():
        lines.append(f"    {law}: {m['ticks']} ticks, distance {m['distance_m']:.3f} m"
                     + "".join(f", {k} RMS {1e3 * v:.2f} mm" for k, v in (m.get("tracking_rms_m") or {}).items()
                               if k in ("O1.z", "heel.z")))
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
    for found in s.get("intruders") or []:
        lines.append(f"  INTRUDER: {found['kind']} {found['namespace'].rstrip('/')}/{found['node']} on "
                     f"{found['topic']}")
    if s.get("ignored"):
        lines.append("  ignored messages (not of the run): " + "; ".join(
            f"{node} {sum(counts.values())} ({_largest(counts)})" for node, counts in s["ignored"].items()))
    if s.get("lost"):
        lines.append(f"  ended (dead or hung): {', '.join(s['lost'])}")
    for node, text in (s.get("observer_faults") or {}).items():
        lines.append(f"  observer {node}: {text}")
    viz = s.get("visualizer_report") or {}
    missed = {t: n for t, n in (viz.get("missing") or {}).items() if isinstance(n, int)}
    if (viz.get("dropped_ticks") or 0) > 1 or missed:     # the last, cut-short tick of a run is never drawn
        lines.append(f"  observer visualizer: drew {viz.get('ticks', 0)} ticks, {viz.get('dropped_ticks', 0)} "
                     f"dropped; inputs that never reached it: {sum(missed.values())}"
                     + (f" ({', '.join(f'{t} {n}' for t, n in missed.items())})" if missed else ""))
    if s.get("lost_by_topic"):
        lines.append(loss_line(s["lost_by_topic"]))
        lines.extend(f"  lost {n} of {s['published'].get(t, 0)} on {t}" for t, n in s["lost_by_topic"].items())
    bad_exits = {n: code for n, code in (s.get("exit_codes") or {}).items() if code not in (0, None)
                 and n not in (s.get("lost") or [])}
    if bad_exits:                # after their reports: the run's data stands, the exit is worth a look
        lines.append("  node exits: " + ", ".join(f"{n} {code}" for n, code in bad_exits.items())
                     + " (see the node logs)")
    if s.get("bag_part"):
        lines.append(f"  bag not finalised: {s['bag_part']} (the recorder did not finish; "
                     f"humanoid_gait.bag.reader reads what it holds)")
    if s.get("bag"):
        total = sum((s.get("recorded") or {}).values())
        lines.append(f"  bag {s['bag']} ({s.get('bag_bytes') or 0} bytes, {total} messages, "
                     f"{s.get('compression')}); missing: {s.get('missing') or 'none'}")
    print("\n".join(lines), flush=True)
