"""The bench's table: every figure beside its target with PASS/MISS, as printed and kept in the JSON."""
from __future__ import annotations

from humanoid_gait.realtime import describe

from .common import (TARGET_BAG_B_PER_SIM_S, TARGET_CORE_RTF, TARGET_CORE_TICK_S, TARGET_LOCKSTEP_RATIO,
                     TARGET_NODE_RSS_B, TARGET_PINOCCHIO_RATIO, TARGET_RT_MISSES, TARGET_RT_P99_JITTER_S, finite)


def ms(seconds) -> str:
    return "—" if seconds is None else f"{1e3 * seconds:.3f} ms"


def _verdict(value, target, better: str) -> str:
    if not finite(value):
        return "—"
    if better == "low":
        return "PASS" if value <= target else "MISS"
    if better == "lt":
        return "PASS" if value < target else "MISS"
    return "PASS" if value >= target else "MISS"


class Table:
    def __init__(self):
        self.rows: list[dict] = []

    def add(self, section, figure, value, shown, target_text="", target=None, better="low", unit=""):
        verdict = _verdict(value, target, better) if target is not None else ""
        self.rows.append({"section": section, "figure": figure, "value": value, "unit": unit, "shown": shown,
                          "target": target_text, "target_value": target, "verdict": verdict})

    def note(self, section, text):
        self.rows.append({"section": section, "figure": text, "value": None, "unit": "", "shown": "",
                          "target": "", "target_value": None, "verdict": "", "note": True})

    def render(self) -> str:
        w_fig = max([len(r["figure"]) for r in self.rows if not r.get("note")] + [20])
        w_val = max([len(r["shown"]) for r in self.rows] + [10])
        w_tgt = max([len(r["target"]) for r in self.rows] + [8])
        lines, section = [], None
        for r in self.rows:
            if r["section"] != section:
                section = r["section"]
                lines.append(f"\n== {section} ==")
            if r.get("note"):
                lines.append(f"   note: {r['figure']}")
            else:
                lines.append(f"   {r['figure']:<{w_fig}}  {r['shown']:>{w_val}}  {r['target']:<{w_tgt}}  "
                             f"{r['verdict']}")
        return "\n".join(lines)


def _ms3(v) -> str:
    return "—" if v is None else f"{1e3 * v:.3f}"


def build_table(res: dict) -> Table:
    t = Table()
    m = res["machine"]
    t.note("machine", f"{m['cpu_model']}, {m['usable_cpus']}/{m['logical_cpus']} CPUs, Python {m['python']}, "
                      f"numpy {m['numpy']}, pinocchio {m.get('pinocchio', '—')}, rclpy {m.get('rclpy', '—')}, "
                      f"load {', '.join(f'{x:.2f}' for x in m.get('load_average_at_start') or [])}"
                      + (f", CPU idle at start {100 * m['cpu_idle_at_start']:.0f} %"
                         if m.get("cpu_idle_at_start") is not None else "")
                      + (f", git {m['git_commit']}" if m.get("git_commit") else ""))
    core = res.get("core")
    if core:
        sec = "1. core tick (in-process runner)"
        if core.get("status") != "ok":
            t.note(sec, f"run {core.get('status')}: {core.get('message')}")
        t.note(sec, f"{core['ticks']} ticks, {core['cycles']} gait cycles, {core['sim_s']:.2f} s simulated, "
                    f"integrator {core['integrator']} x{core['substeps']}")
        if core.get("passes", 1) > 1:
            each = ", ".join(f"{r:.1f}x" for r in core["pass_real_time_factors"] if r)
            t.note(sec, f"each tick's best of {core['passes']} passes"
                        f"{'' if core.get('per_tick_best_of_passes') else ' (passes differ: first pass only)'}; "
                        f"real-time factor of each pass on its own: {each}")
        for kind in ("SS", "DS"):
            s = core["tick_s"][kind]
            t.add(sec, f"tick {kind} median (n={s['n']})", s["median"], ms(s["median"]), "≤ 0.200 ms",
                  TARGET_CORE_TICK_S, unit="s")
            t.add(sec, f"tick {kind} p95", s["p95"], ms(s["p95"]), "≤ 0.200 ms", TARGET_CORE_TICK_S, unit="s")
        s = core["tick_s"]["switch"]
        if s["n"]:
            t.add(sec, f"tick with phase switch, median (n={s['n']})", s["median"], ms(s["median"]), unit="s")
        rtf = core["real_time_factor"]
        t.add(sec, "real-time factor", rtf, f"{rtf:.2f} x", "≥ 50 x", TARGET_CORE_RTF, better="high")
        split = ", ".join(f"{k} {1e3 * v:.3f}" for k, v in core["stage_mean_s"].items()
                          if v is not None and k not in ("ds_qp_build", "ds_qp_solve"))
        t.note(sec, f"mean ms per tick by stage (wall): {split}")
        cpu = core.get("cpu")
        if cpu:
            rtf = cpu["real_time_factor"]
            t.add(sec, "real-time factor on CPU time (thread_time)", rtf, f"{rtf:.2f} x", "≥ 50 x",
                  TARGET_CORE_RTF, better="high")
            for kind in ("all", "SS", "DS"):
                s = cpu["tick_s"][kind]
                if s["n"]:
                    t.add(sec, f"CPU per tick, {kind} mean (n={s['n']})", s["mean"], ms(s["mean"]),
                          "≤ 0.200 ms" if kind == "all" else "", TARGET_CORE_TICK_S if kind == "all" else None,
                          unit="s")
            by = cpu["stage_mean_by_kind_s"]
            split = ", ".join(f"{k} {1e3 * cpu['stage_mean_s'][k]:.3f} (SS {_ms3(by[k]['SS'])} / DS {_ms3(by[k]['DS'])})"
                              for k in cpu["stage_mean_s"] if k not in ("ds_qp_build", "ds_qp_solve"))
            t.note(sec, f"CPU ms per tick by stage, mean over all ticks (SS / DS ticks): {split}")
            qp = cpu.get("ds_qp_per_ds_tick_s")
            if qp:
                t.add(sec, "DS contact QP, CPU per DS tick (build + solve)", qp["total"],
                      f"{ms(qp['total'])} ({ms(qp['build'])} + {ms(qp['solve'])})", unit="s")
                t.add(sec, "DS contact QP, CPU per tick (all ticks)", cpu["ds_qp_per_tick_s"],
                      ms(cpu["ds_qp_per_tick_s"]), unit="s")
    pino = res.get("pinocchio")
    if pino:
        sec = "2. plant direct dynamics vs Pinocchio (same states)"
        if pino.get("status") != "ok":
            t.note(sec, f"skipped: {pino.get('message')}")
        else:
            for kind in ("SS", "DS"):
                p = pino[kind]
                t.add(sec, f"{kind} ours median (n={p['ours_s']['n']})", p["ours_s"]["median"],
                      ms(p["ours_s"]["median"]), unit="s")
                t.add(sec, f"{kind} Pinocchio median", p["pinocchio_s"]["median"], ms(p["pinocchio_s"]["median"]),
                      unit="s")
                r = p["ratio_median"]
                t.add(sec, f"{kind} ratio ours/Pinocchio", r, f"{r:.1f} x" if finite(r) else "—", "≤ 10 x",
                      TARGET_PINOCCHIO_RATIO)
                g = p.get("ours_general_s")
                if g:
                    t.add(sec, f"{kind} ours, general functions (reference path)", g["median"], ms(g["median"]),
                          unit="s")
            kkt = pino["DS"].get("pinocchio_kkt_s")
            if kkt:
                t.add(sec, "DS Pinocchio KKT in numpy (test reference), median", kkt["median"], ms(kkt["median"]),
                      unit="s")
                r = pino["DS"]["ratio_median_kkt"]
                t.add(sec, "DS ratio ours/Pinocchio KKT", r, f"{r:.1f} x", unit="")
            t.note(sec, f"Pinocchio: SS {pino['SS'].get('pinocchio_method')}, DS {pino['DS'].get('pinocchio_method')}")
            kkt_diff = pino["DS"].get("max_rel_diff_qdd_kkt", 0)
            t.note(sec, f"agreement: max rel. q̈ difference SS {pino['SS']['max_rel_diff_qdd']:.1e}, "
                        f"DS {pino['DS']['max_rel_diff_qdd']:.1e} (KKT {kkt_diff:.1e})")
    ros = res.get("ros")
    if ros:
        sec = "3. ROS graph, lockstep (ticks/s)"
        if ros.get("status") == "skipped":
            t.note(sec, f"skipped: {ros.get('message')}")
        else:
            t.note(sec, f"executor {ros.get('executor')}, {ros.get('sim_s'):g} s simulated per run, "
                        f"best of {ros.get('repeats')} run(s), "
                        + ("with the visualizer" if ros.get("visualizer") else "without the visualizer (--no-viz)"))
            for mode in ("processes", "composed"):
                g, e = ros["graph"].get(mode, {}), ros["empty"].get(mode, {})
                t.add(sec, f"graph, {mode}" + (" (recorder on)" if mode == "processes" else ""),
                      g.get("ticks_per_s"), _tps(g.get("ticks_per_s")), unit="1/s")
                t.add(sec, f"empty pipeline, {mode}, serialized CDR", e.get("ticks_per_s"), _tps(e.get("ticks_per_s")),
                      unit="1/s")
                et = (ros.get("empty_typed") or {}).get(mode, {})
                t.add(sec, f"empty pipeline, {mode}, message objects", et.get("ticks_per_s"),
                      _tps(et.get("ticks_per_s")), unit="1/s")
                r = ros["ratio"].get(mode)
                t.add(sec, f"{mode}: tick time ours/empty (CDR floor)", r, f"{r:.2f} x" if finite(r) else "—",
                      "≤ 1.5 x", TARGET_LOCKSTEP_RATIO)
                r = (ros.get("ratio_typed") or {}).get(mode)
                t.add(sec, f"{mode}: tick time ours/empty (message-object floor)", r,
                      f"{r:.2f} x" if finite(r) else "—", "≤ 1.5 x", TARGET_LOCKSTEP_RATIO)
            tuned = ros.get("tuned")
            if tuned:
                t.note(sec, "tuned: as bringup --rt-tuning (" + describe(tuned.get("rt_tuning"))
                       + "), the empty pipelines likewise")
                for mode in ("processes", "composed"):
                    g, e, et = (tuned[k].get(mode, {}) for k in ("graph", "empty", "empty_typed"))
                    t.add(sec, f"tuned, {mode}: graph; empty CDR / objects", g.get("ticks_per_s"),
                          f"{_tps(g.get('ticks_per_s'))}; {_tps(e.get('ticks_per_s'))} / {_tps(et.get('ticks_per_s'))}",
                          unit="1/s")
                    for key, floor in (("ratio", "CDR floor"), ("ratio_typed", "message-object floor")):
                        r = tuned[key].get(mode)
                        t.add(sec, f"tuned, {mode}: tick time ours/empty ({floor})", r,
                              f"{r:.2f} x" if finite(r) else "—", "≤ 1.5 x", TARGET_LOCKSTEP_RATIO)
            v = ros.get("graph_with_visualizer_ticks_per_s")
            if v is not None:
                t.add(sec, "graph as bringup's default (+ visualizer), processes", v, _tps(v), unit="1/s")
            for mode in ("processes", "composed"):
                g, e = ros["graph"].get(mode, {}), ros["empty"].get(mode, {})
                if len(g.get("all_ticks_per_s", [])) > 1 or len(e.get("all_ticks_per_s", [])) > 1:
                    et = (ros.get("empty_typed") or {}).get(mode, {})
                    t.note(sec, f"{mode}, every run: graph {_tps_list(g.get('all_ticks_per_s'))}, "
                                f"empty CDR {_tps_list(e.get('all_ticks_per_s'))}, "
                                f"empty objects {_tps_list(et.get('all_ticks_per_s'))}")
            for msg in ros.get("problems", []):
                t.note(sec, msg)
    for key, title in (("realtime", "4. real-time mode (100 Hz)"),
                       ("realtime_composed", "4b. real-time mode (100 Hz), --composed")):
        _realtime_rows(t, res.get(key), title)
    floor = res.get("realtime_delivery_floor")
    if floor:
        sec = "4c. real-time delivery floor: one /clock publisher at 100 Hz and the probe, nothing else"
        t.note(sec, "real-time tuning as the graph's runs: " + describe(floor.get("rt_tuning")))
        if floor.get("status") != "ok":
            t.note(sec, f"run {floor.get('status')}: {floor.get('message')}")
        else:
            j = floor.get("jitter_s") or {}
            t.add(sec, "jitter at the probe p50 / p99 / max", j.get("p99"),
                  f"{ms(j.get('median'))} / {ms(j.get('p99'))} / {ms(j.get('max'))}", unit="s")
            late = floor.get("start_lateness_s") or {}
            t.add(sec, "publisher's own lateness p50 / p99 / max", late.get("p99"),
                  f"{ms(late.get('median'))} / {ms(late.get('p99'))} / {ms(late.get('max'))}", unit="s")
            t.note(sec, "what this machine and rclpy give a subscriber of a 100 Hz topic with nothing else "
                        "running (its own run: the VM's noise moves it from run to run; an idle vCPU also "
                        "wakes more slowly than a busy one)")
    fp = res.get("footprint")
    if fp:
        sec = "5. footprint"
        for name, b in sorted((fp.get("peak_rss_bytes") or {}).items()):
            t.add(sec, f"peak RSS {name}", b, f"{b / 1e6:.1f} MB", "< 150 MB", TARGET_NODE_RSS_B, better="lt", unit="B")
        for name, b in sorted((fp.get("composed_peak_rss_bytes") or {}).items()):
            t.add(sec, f"peak RSS composed: {name}", b, f"{b / 1e6:.1f} MB", unit="B")
        b = fp.get("empty_node_peak_rss_bytes")
        if b:
            t.add(sec, "peak RSS of an empty-pipeline node (rclpy floor)", b, f"{b / 1e6:.1f} MB", unit="B")
        b = fp.get("bag_bytes_per_sim_s")
        t.add(sec, "bag per simulated second", b, "—" if b is None else f"{b / 1e6:.3f} MB", "≤ 1 MB",
              TARGET_BAG_B_PER_SIM_S, unit="B/s")
        s = fp.get("startup_to_first_tick_s")
        t.add(sec, "bringup start-up to first tick", s, "—" if s is None else f"{s:.2f} s", unit="s")
        s = fp.get("processes_ready_after_s")
        if s is not None:
            t.add(sec, "bringup (processes): all nodes ready after", s, f"{s:.2f} s", unit="s")
        s = fp.get("composed_startup_ready_s")
        if s is not None:
            t.add(sec, "bringup --composed: all nodes ready after", s, f"{s:.2f} s", unit="s")
        for msg in fp.get("notes", []):
            t.note(sec, msg)
    return t


def _realtime_rows(t: Table, rt: dict | None, sec: str) -> None:
    if not rt:
        return
    if rt.get("status") == "skipped":
        t.note(sec, f"skipped: {rt.get('message')}")
    else:
        t.note(sec, f"{rt.get('sim_s_requested'):g} s at 100 Hz, {rt.get('mode')}, executor {rt.get('executor')}, "
                    + ("with" if rt.get("visualizer") else "without") + " the visualizer"
                    + ("" if rt.get("status") == "ok" else f"; run {rt.get('status')}: {rt.get('message')}"))
        misses = rt.get("deadline_misses")
        t.add(sec, f"missed deadlines (of {rt.get('ticks')} ticks)", misses,
              "—" if misses is None else str(misses), "= 0", TARGET_RT_MISSES)
        j = rt.get("jitter_s") or {}
        t.add(sec, "tick jitter p50", j.get("median"), ms(j.get("median")), unit="s")
        t.add(sec, "tick jitter p99", j.get("p99"), ms(j.get("p99")), "< 1 ms", TARGET_RT_P99_JITTER_S,
              better="lt", unit="s")
        t.add(sec, "tick jitter max", j.get("max"), ms(j.get("max")), unit="s")
        lj = rt.get("loop_priority_jitter_s")
        if lj:
            t.add(sec, "same, probe at the loop's own priority: p50 / p99 / max", lj.get("p99"),
                  f"{ms(lj.get('median'))} / {ms(lj.get('p99'))} / {ms(lj.get('max'))}", "< 1 ms",
                  TARGET_RT_P99_JITTER_S, better="lt", unit="s")
        lag = rt.get("final_lag_s")
        t.add(sec, "lag behind the 100 Hz grid at the end", lag, ms(lag), unit="s")
        rate = rt.get("ticks_per_s")
        t.add(sec, "achieved tick rate", rate, _tps(rate), unit="1/s")
        first = rt.get("first_tick_s")
        if first is not None:
            t.add(sec, "first tick (one-time set-up; the schedule starts after it)", first, ms(first), unit="s")
        late = rt.get("start_lateness_s") or {}
        if late:
            t.add(sec, "tick start at the plant, lateness p50 / p99 / max", late.get("p99"),
                  f"{ms(late.get('median'))} / {ms(late.get('p99'))} / {ms(late.get('max'))}", "< 1 ms",
                  TARGET_RT_P99_JITTER_S, better="lt", unit="s")
        t.note(sec, "tick jitter = |interval between consecutive tick starts - 10 ms|, from the arrival of "
                    "/clock at a subscriber in its own process (so it includes delivery); the plant's own "
                    "start lateness is how late it began each tick against its 100 Hz schedule")
        t.note(sec, "real-time tuning: " + describe(rt.get("rt_tuning"))
               + "; the probe: " + describe(rt.get("probe_rt_tuning"), fifo_only=True))


def _tps_list(values) -> str:
    return "[" + ", ".join(f"{v:.0f}" for v in values or []) + "] /s"


def _tps(x) -> str:
    return "—" if not finite(x) else f"{x:.0f} /s"


def render_profile(prof: dict, top: int = 20) -> str:
    lines = [f"\n== core profile (cProfile, {prof['ticks']} ticks; µs per tick) ==",
             f"   {'own':>8} {'cum':>8} {'share':>6} {'calls/tick':>10}  function"]
    for r in prof["top_own"][:top]:
        lines.append(f"   {r['own_us_per_tick']:8.1f} {r['cumulative_us_per_tick']:8.1f} "
                     f"{100 * (r.get('own_share') or 0):5.1f}% {r['calls_per_tick']:10.1f}  "
                     f"{r['function']} ({r['where']})")
    lines.append("   -- cumulative, core functions --")
    for r in prof["top_cumulative_core"][:top]:
        lines.append(f"   {r['own_us_per_tick']:8.1f} {r['cumulative_us_per_tick']:8.1f} {'':>6} "
                     f"{r['calls_per_tick']:10.1f}  {r['function']} ({r['where']})")
    return "\n".join(lines)
