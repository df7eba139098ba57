"""In-process runner: wires the stages tick by tick (the order the ROS graph follows) and records
every signal. ``python -m humanoid_gait.sim --cycles 2`` prints a summary.

Its parts live in humanoid_gait.runner: the stages (runner/stages.py), the recorded signals
(runner/signals.py), when a run ends (runner/run_rule.py, shared with the plant node) and the summary
metrics (runner/metrics.py). The names below are re-exported for the tools and tests that use them.
"""
from __future__ import annotations

import sys
import time
from types import SimpleNamespace

import numpy as np

from .config import ALLOW_UNTESTED, ConfigError, check_tested_body, parse_override
from .control.api import EFFORT
from .control.contract import ContractMonitor
from .control.parameters import load_run_config
from .errors import GaitError, NumericalFailure
from .model.phases import PHASES
from .options import OneLineParser, whole_number
from .runner.metrics import contact_lines, run_summary
from .runner.run_rule import RunRule
from .runner.signals import REF_LABELS, Record, actual_outputs, ground_rows, padded_reference  # noqa: F401
from .runner.stages import STAGES, build_model, build_stage, build_stages  # noqa: F401
from .runner.switching import LawSwitcher, SwitchError, parse_schedule, schedule_laws
from .control.law_stage import LawStage
from .control.registry import ControllerLoadError, build_law


def tick_once(st: SimpleNamespace):
    """Tick k up to the torques (the plant then steps). Returns (phase, points, velocities,
    ref, u, T). An effort-level law's command is T itself (the computed-torque stage is bypassed)
    and u is NaN."""
    pts = st.plant.key_points()
    phase = st.selector.select(st.plant.phase, pts)
    st.plant.set_phase(phase)
    pts = st.plant.key_points()
    vel = st.plant.key_point_velocities()
    ref = st.reference.update(st.plant.t, phase, pts, vel)
    switcher = getattr(st, "switcher", None)
    if switcher is not None:                   # the law of this tick (after a switch due at it)
        st.controller = switcher.select(st.plant.tick, phase)
    command = st.controller.step(st.plant.tick, st.plant.t, phase, st.plant.q, st.plant.qd, pts, vel, ref)
    if st.controller.command_interface == EFFORT:
        return phase, pts, vel, ref, np.full(12, np.nan), command
    T = st.torque.compute(phase, st.plant.q, st.plant.qd, command)
    return phase, pts, vel, ref, command, T


def build_switcher(cfg: dict, model, initial, schedule=None, extra_laws=()) -> LawSwitcher:
    """Every law of a run built before tick 0: `initial` (a law object or spec; None =
    simulation.controller), those of `extra_laws` and of the switch schedule (`schedule`: 'TICK:LAW'
    items; None = simulation.switch)."""
    requests = parse_schedule(cfg["simulation"]["switch"] if schedule is None else schedule)
    if initial is None or isinstance(initial, str):
        first = str(initial or cfg["simulation"]["controller"])
        laws = {first: build_law(first, model, cfg)}
    else:
        stage = initial if isinstance(initial, LawStage) else build_law(initial, model, cfg)
        first = str(stage.label)
        laws = {first: stage}
    source = {r.law: f"switch {r.text()}" for r in reversed(requests)}
    for spec in schedule_laws(first, requests, extra_laws)[1:]:
        where = source.get(spec, f"switch_laws {spec!r}")
        try:
            laws[spec] = build_law(spec, model, cfg)
        except ControllerLoadError as error:        # say where the law was asked for
            raise SwitchError(f"{where}: {error}") from None
        interface, wanted = laws[spec].command_interface, laws[first].command_interface
        if interface != wanted:        # the torque stage and the plant follow one interface per run
            raise SwitchError(f"{where}: law {spec!r} commands {interface}, the run's first law {first!r} "
                              f"{wanted}: a run switches between laws of one command interface")
    return LawSwitcher(laws, first, requests)


class Simulation:
    """The loop in one process. `switch`: the switch schedule ('TICK:LAW' items; None =
    simulation.switch)."""

    def __init__(self, cfg: dict | None = None, controller=None, switch=None):
        self.cfg = cfg if cfg is not None else load_run_config(controller=controller if isinstance(
            controller, str) else None)
        self.stages = build_stages(self.cfg, controller=controller)
        self.stages.switcher = build_switcher(self.cfg, self.stages.model, self.stages.controller, switch)
        law = self.stages.controller
        self.contract = ContractMonitor(self.cfg["simulation"]["contract_tolerance"], law.name,
                                        law.command_interface)

    def run(self, cycles: int | None = 2, duration: float | None = None,
            progress=None, max_duration: float | None = None, on_cycle=None) -> Record:
        """Run from the starting phase for `cycles` full gait cycles (a cycle ends when the
        start phase comes round again) or `duration` seconds of simulated time; `max_duration`
        [s] overrides the stall limit (runner/run_rule.py). `on_cycle(rec, completed)` is called
        when a cycle completes and the run goes on (rec.rows hold lists of the ticks so far); a true
        return value stops the run there (status "stopped")."""
        st = self.stages
        rec = Record(reaction_labels=st.plant.reaction_labels, body_weight=st.model.params.weight,
                     laws=tuple(st.switcher.names))
        rule = RunRule(int(st.plant.phase), cycles=cycles, duration=duration, stall_after=max_duration)
        if rule.unbounded:
            raise ValueError("Simulation.run: give cycles, duration or max_duration (nothing would end the run)")
        wall0 = time.perf_counter()
        try:
            while True:
                t, tick = st.plant.t, st.plant.tick
                kind, reason = rule.before_tick(t, tick)
                if kind:
                    if kind == "stalled":
                        rec.status, rec.message = "stalled", reason
                    break
                try:
                    phase, pts, vel, ref, u, T = tick_once(st)
                except (np.linalg.LinAlgError, FloatingPointError) as exc:
                    raise NumericalFailure(f"controller/torque stage: {exc}", tick,
                                           PHASES[st.plant.phase]) from exc
                cycles_before = rule.completed
                if rule.phase_selected(phase):
                    break
                if on_cycle is not None and rule.completed != cycles_before and on_cycle(rec, rule.completed):
                    rec.status, rec.message = "stopped", f"stopped by the caller after {rule.completed} gait cycles"
                    break
                q, qd = st.plant.q.copy(), st.plant.qd.copy()
                ref_p, ref_v = padded_reference(ref)
                kin = st.plant.kinematics()                  # the state of tick k, for the contract
                out = st.plant.step(T)
                residual, loop_violation = self.contract.measure(kin, u, out.qdd)
                rec.append(t=t, tick=tick, phase=phase, q=q, qd=qd, qdd=out.qdd, u=u,
                           torques=T, reactions=out.reactions, ground=ground_rows(out.ground), points=pts,
                           point_velocities=vel, ref_p=ref_p, ref_v=ref_v, ref_dt=ref.dt,
                           loop_error=out.loop_error, loop_orientation_error=out.loop_orientation_error,
                           conditioning=out.conditioning, contact=out.contact_rows,
                           accel_residual=residual, loop_violation=loop_violation, law=st.switcher.index)
                self.contract.law = st.controller.name          # the law that computed this tick
                self.contract.check(tick, phase, residual, loop_violation)
                st.plant.check_contacts(out)
                if progress is not None:
                    progress(t, phase, rule.completed)
        except GaitError as exc:
            rec.status, rec.message = "failed", str(exc)
        rec.cycles = rule.completed
        rec.wall_time = time.perf_counter() - wall0
        return rec.finish()


def summarize(rec: Record) -> dict:
    """The run's summary: runner.metrics.run_summary (the same definitions as analyze and bringup's
    summary) and what only the in-process run knows (status, wall time, loop error)."""
    summary = run_summary(rec.rows, rec.body_weight, rec.laws)
    o1_z = rec["points"][:, 0, 2]
    dur = summary.get("duration_s", 0.0)
    return {
        "status": rec.status, "message": rec.message, "ticks": rec.n_ticks, "cycles": rec.cycles,
        **summary,
        "o1_z_min": o1_z.min(), "o1_z_max": o1_z.max(),
        "wall_time_s": rec.wall_time, "real_time_factor": dur / rec.wall_time if rec.wall_time else 0.0,
        "max_loop_error_m": float(rec["loop_error"].max()),
        "max_accel_residual": _nanmax(rec["accel_residual"]),
        "max_loop_violation": _nanmax(rec["loop_violation"]),
    }


def _nanmax(values) -> float:
    values = np.asarray(values, float)
    return float(np.nanmax(values)) if values.size and np.isfinite(values).any() else float("nan")


def main(argv=None) -> int:
    ap = OneLineParser(prog="python -m humanoid_gait.sim",
                       description="Run the walker in-process and print a summary.")
    ap.add_argument("--cycles", type=whole_number(1), default=2, help="gait cycles to run (default 2)")
    ap.add_argument(ALLOW_UNTESTED, action="store_true",
                    help="run a body outside the tested range (humanoid_gait.config.TESTED_MASS, TESTED_HEIGHT)")
    ap.add_argument("--params", help="ROS 2 parameter file overriding config/walker.yaml")
    ap.add_argument("--save", metavar="NPZ", help="write every per-tick signal to this file")
    ap.add_argument("--controller", help="control law: opc | resolved_acceleration | "
                                         "package.module:Class | entry-point name")
    ap.add_argument("--switch", action="append", default=None, metavar="TICK:LAW",
                    help="switch to LAW at tick TICK (repeatable; default simulation.switch)")
    ap.add_argument("overrides", nargs="*", help="key:=value overrides (dotted keys)")
    a = ap.parse_args(argv)
    try:                                  # a configuration mistake: one line, exit 2, nothing simulated
        cfg = load_run_config(a.params, dict(parse_override(o) for o in a.overrides), controller=a.controller)
        if not a.allow_untested:
            check_tested_body(cfg)
        sim = Simulation(cfg, controller=a.controller, switch=a.switch)
    except (ConfigError, GaitError, ValueError) as error:    # SwitchError, ControllerLoadError are ValueErrors
        print(f"{ap.prog}: configuration error: {' '.join(str(error).split())}", file=sys.stderr)
        return 2
    rec = sim.run(cycles=a.cycles)
    if a.save:
        rec.save(a.save)
    for k, v in summarize(rec).items():
        if k == "contact":
            v = contact_lines(v)
        elif k in ("peak_torque_Nm", "tracking_rms_m"):
            v = ", ".join(f"{n}={x:.4g}" if x is not None else f"{n}=-" for n, x in v.items())
        elif k == "phases":
            v = " ".join(v)
        elif k == "by_law":
            v = "; ".join(f"{law}: {m['ticks']} ticks" for law, m in v.items())
        print(f"{k:18s} {v}")
    return 0 if rec.status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
