#!/usr/bin/env python3
"""Cost of the double-support contact QP (computed_torque.distribution: contact_qp).

    python scripts/bench_ds_qp.py [--cycles 2] [--repeats 20] [key:=value ...]

1. Runs the in-process loop for `--cycles` gait cycles with the QP and records every problem the
   QP solver is handed (the hard 6-variable problem and, when it is infeasible, the elastic one).
2. Times, per tick type (SS / DS), the whole in-process tick (selector, reference, controller,
   computed torque, plant) with `min_norm` and with `contact_qp`, and the DS computed-torque stage
   alone; the QP's cost per DS tick split into the problem build (kernel) and the solve.
3. Solves the recorded problems with every installed candidate (daqp, quadprog, proxsuite, osqp
   directly and through qpsolvers): median / max time per solve, agreement with the reference
   (daqp) solution and the largest row violation; proxsuite and daqp also warm-started from the
   previous tick's solution.
Prints a table; no assertions (timings belong in a benchmark, not in the tests).
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from humanoid_gait.config import load_config, parse_override  # noqa: E402
from humanoid_gait.control import contact_distribution as cd  # noqa: E402
from humanoid_gait.model.phases import is_double_support  # noqa: E402
from humanoid_gait.sim import build_stages, tick_once  # noqa: E402


class Recorder:
    """Forwards to a solver and keeps each problem it was handed."""

    def __init__(self, inner):
        self.inner = inner
        self.problems = []

    def solve(self, H, g, G, h, n_pos=0):
        self.problems.append((H.copy(), g.copy(), G.copy(), h.copy(), n_pos))
        return self.inner.solve(H, g, G, h, n_pos)


def run(cfg, cycles, recorder=None):
    """Per-tick wall times (s) by tick type, the torque stage's DS times and (contact_qp) the
    QP kernel's and the solver's times per DS tick."""
    st = build_stages(cfg)
    d = st.torque.distribution
    parts = {"kernel": [], "solve": []}
    if d is not None:
        if recorder is not None:
            recorder.inner = d.solver
            d.solver = recorder
        d._qp_kernel = _timed(d._qp_kernel, parts["kernel"])
        d.solver = _TimedSolver(d.solver, parts["solve"])
    times = {"SS": [], "DS": []}
    torque_ds = []
    start = st.plant.phase
    prev = start
    done = 0
    compute = st.torque.compute

    def timed_compute(*a):
        t0 = time.perf_counter()
        out = compute(*a)
        if is_double_support(a[0]):
            torque_ds.append(time.perf_counter() - t0)
        return out
    st.torque.compute = timed_compute
    while st.plant.t < 4.0 * cycles + 2:
        t0 = time.perf_counter()
        phase, pts, vel, ref, u, T = tick_once(st)
        if phase == start and prev != start:
            done += 1
            if done >= cycles:
                break
        prev = phase
        st.plant.step(T)
        times["DS" if is_double_support(phase) else "SS"].append(time.perf_counter() - t0)
    return times, torque_ds, st, parts


def _timed(fn, sink):
    def call(*a):
        t0 = time.perf_counter()
        out = fn(*a)
        sink.append(time.perf_counter() - t0)
        return out
    return call


class _TimedSolver:
    def __init__(self, inner, sink):
        self.inner, self.sink, self.name = inner, sink, getattr(inner, "name", "")

    def solve(self, *a, **kw):
        t0 = time.perf_counter()
        out = self.inner.solve(*a, **kw)
        self.sink.append(time.perf_counter() - t0)
        return out


def quasi_static_problems(cfg, recorder):
    """The problems of the quasi-static double support of test_contact_distribution (pelvis swaying
    from over the trailing toe to the leading foot, qd = u = 0): feasible ones."""
    from humanoid_gait.dynamics.reinit import double_support_posture
    from humanoid_gait.sim import build_model
    model = build_model(cfg)
    d = cd.ContactDistribution(model, cfg["computed_torque"]["contact_qp"], cfg["contact"], 0.01, -0.04)
    recorder.inner = d.solver
    d.solver = recorder
    chain = model.chain("LDS")
    idx = chain.active
    d.single_support("right", model.params.weight)
    for s in np.linspace(0.0, 1.0, 40):
        o1 = np.array([0.04 + 0.10 * s, -0.065 + 0.165 * s, 0.74])
        q = double_support_posture(model, "LDS", o1, 0.0, np.array([0.1, 0.08, 0.0]), np.array([-0.22, -0.08, 0.0]))
        d.torques(chain, q[idx], np.zeros(11), np.zeros(11), np.ones(11), 1e-9)


def stage_cpu_times(cfg_qp, reps=30, n=100):
    """CPU time [us] of one computed-torque call (best of reps x n; CPU time, so the figure does
    not count the other processes of a shared machine) with min_norm and with contact_qp, on a
    feasible double-support state (quasi-static) and on an infeasible one (a DS tick of today's
    run, 60 ticks in)."""
    from humanoid_gait.control.computed_torque import ComputedTorque
    from humanoid_gait.dynamics.reinit import double_support_posture
    st = build_stages(cfg_qp)
    for _ in range(60):
        phase, pts, vel, ref, u, T = tick_once(st)
        st.plant.step(T)
    phase, pts, vel, ref, u, T = tick_once(st)
    model = st.model
    mk = lambda mode: ComputedTorque(model, dict(cfg_qp["computed_torque"], distribution=mode), 1e-9,  # noqa: E731
                                     cfg_qp["contact"], 0.01, 0.02)
    qp, mn = mk("contact_qp"), mk("min_norm")
    qs = double_support_posture(model, "LDS", np.array([0.09, 0.0, 0.74]), 0.0, np.array([0.1, 0.08, 0.0]),
                                np.array([-0.22, -0.08, 0.0]))
    cases = {"feasible (quasi-static)": ("LDS", qs, np.zeros(12), np.zeros(12), None),
             "infeasible (run tick 61)": (phase, st.plant.q.copy(), st.plant.qd.copy(), np.asarray(u).copy(), "left")}

    def best(f):
        b = 1e9
        for _ in range(reps):
            t0 = time.process_time()
            for _ in range(n):
                f()
            b = min(b, (time.process_time() - t0) / n)
        return 1e6 * b
    out = {}
    for label, (ph, q, qd, uu, stance) in cases.items():
        d = qp.distribution

        def f():
            d.reset()
            if stance:
                d.single_support(stance, 500.0)
            qp.compute(ph, q, qd, uu)
        f()
        out[label] = (d.info["status"], best(lambda: mn.compute(ph, q, qd, uu)), best(f))
    return out


def solvers():
    out = {}
    for name in cd.SOLVERS:
        try:
            out[name] = cd.make_solver(name)
        except ImportError as exc:
            print(f"  ({name} not installed: {exc})")
    try:
        import qpsolvers
        for name in ("daqp", "quadprog", "proxqp", "osqp"):
            if name in qpsolvers.available_solvers:
                out[f"qpsolvers/{name}"] = QpsolversSolver(name)
    except ImportError:
        print("  (qpsolvers not installed)")
    return out


class QpsolversSolver:
    def __init__(self, name):
        import qpsolvers
        self.qpsolvers = qpsolvers
        self.name = name
        self.kw = {"eps_abs": 1e-9, "eps_rel": 0.0} if name in ("proxqp", "osqp") else {}
        if name == "osqp":
            self.kw = {"eps_abs": 1e-9, "eps_rel": 1e-9, "polishing": True, "max_iter": 20000}

    def solve(self, H, g, G, h, n_pos=0):
        lb = None
        if n_pos:
            lb = np.full(H.shape[0], -np.inf)
            lb[:n_pos] = 0.0
        G_ = G
        if self.name == "osqp":
            import scipy.sparse as sp
            H = sp.csc_matrix(H)
            G_ = sp.csc_matrix(G)
        x = self.qpsolvers.solve_qp(H, g, G_, h, lb=lb, solver=self.name, **self.kw)
        return x is not None, (x if x is not None else np.zeros(H.shape[0])), 0


def objective(H, g, x):
    return 0.5 * x @ H @ x + g @ x


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--cycles", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=20, help="solves of each recorded problem")
    ap.add_argument("--passes", type=int, default=3, help="timed runs of each configuration")
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    ov = dict(parse_override(o) for o in a.overrides)
    base = load_config(None, {**ov, "computed_torque.distribution": "min_norm"})
    qp = load_config(None, {**ov, "computed_torque.distribution": "contact_qp"})
    run(qp, 1)                                     # compile / load the kernels
    run(base, 1)
    rec = Recorder(None)
    _, _, st, _ = run(qp, a.cycles, rec)
    d = st.torque.distribution
    med = lambda v: 1e3 * float(np.median(v)) if len(v) else float("nan")   # noqa: E731
    mean = lambda v: 1e3 * float(np.mean(v)) if len(v) else float("nan")    # noqa: E731
    # passes alternate between the two configurations; each figure is the best pass (the
    # machine is shared: the best pass is the least disturbed)
    best = {}
    for _ in range(a.passes):
        for label, c in (("min_norm", base), ("contact_qp", qp)):
            t, tds, _, parts = run(c, a.cycles)
            allt = t["SS"] + t["DS"]
            fig = {"SS median": med(t["SS"]), "DS median": med(t["DS"]), "DS mean": mean(t["DS"]),
                   "all mean": mean(allt), "torque DS median": med(tds), "torque DS mean": mean(tds),
                   "kernel median": med(parts["kernel"]), "solve median": med(parts["solve"]),
                   "solve mean per DS tick": 1e3 * sum(parts["solve"]) / max(len(tds), 1)}
            b = best.setdefault(label, fig)
            for k, v in fig.items():
                b[k] = min(b[k], v) if np.isfinite(v) else b[k]
    print(f"in-process tick [ms] (best of {a.passes} passes)  SS median  DS median   DS mean  all mean  x real time")
    for label, f in best.items():
        print(f"  {label:30s} {f['SS median']:10.3f} {f['DS median']:10.3f} {f['DS mean']:9.3f} "
              f"{f['all mean']:9.3f} {10.0 / f['all mean']:11.0f}")
    f0, f1 = best["min_norm"], best["contact_qp"]
    print(f"computed torque per DS tick [ms]: min_norm {f0['torque DS median']:.3f} median / {f0['torque DS mean']:.3f} mean; "
          f"contact_qp {f1['torque DS median']:.3f} / {f1['torque DS mean']:.3f}")
    print(f"  of which the QP kernel (contact_kernels.ds_qp) {f1['kernel median']:.3f} median, the solver "
          f"{f1['solve median']:.3f} median per call, {f1['solve mean per DS tick']:.3f} mean per DS tick")
    print(f"whole core: contact_qp / min_norm = {f1['all mean'] / f0['all mean']:.3f} per tick on average "
          f"(50x real time needs <= 0.2 ms per tick)")
    print("computed-torque call, CPU time [us] (best of 30 x 100):")
    for label, (status, t_mn, t_qp) in stage_cpu_times(qp).items():
        print(f"  {label:28s} QP status {status:6s} min_norm {t_mn:7.1f}  contact_qp {t_qp:7.1f}  (+{t_qp - t_mn:.1f})")
    from importlib.metadata import PackageNotFoundError, version
    vers = []
    for pkg in ("daqp", "quadprog", "proxsuite", "osqp", "qpsolvers"):
        try:
            vers.append(f"{pkg} {version(pkg)}")
        except PackageNotFoundError:
            pass
    print("solvers:", ", ".join(vers))
    hard = [p for p in rec.problems if p[4] == 0]
    elastic = [p for p in rec.problems if p[4] > 0]
    qs = Recorder(None)
    quasi_static_problems(qp, qs)
    feasible = [p for p in qs.problems if p[4] == 0]
    print(f"recorded run: DS ticks {d.ds_ticks}, with slack {d.slack_ticks}; problems: {len(hard)} hard "
          f"({hard[0][2].shape if hard else '-'}), {len(elastic)} elastic ({elastic[0][2].shape if elastic else '-'})")
    cands = solvers()
    ref = cands["daqp"]
    for kind, probs in (("feasible (quasi-static DS, 40 ticks)", feasible), ("run's hard (infeasible today)", hard),
                        ("run's elastic", elastic)):
        if not probs:
            continue
        refs = [ref.solve(*p) for p in probs]
        print(f"\n{kind} problems: solver            median [us]   max [us]   iters   |dx| max    d(obj) max   viol max [N]  infeasible")
        for name, s in cands.items():
            ts, dx, dobj, viol, bad, its = [], 0.0, 0.0, 0.0, 0, []
            for p, (rok, rx, _) in zip(probs, refs):
                H, g, G, h, n_pos = p
                for r in range(a.repeats):
                    t0 = time.perf_counter()
                    ok, x, it = s.solve(H, g, G, h, n_pos)
                    ts.append(time.perf_counter() - t0)
                its.append(it)
                if ok != rok:
                    bad += 1
                if ok and rok:
                    dx = max(dx, float(np.abs(x - rx).max()))
                    dobj = max(dobj, abs(objective(H, g, x) - objective(H, g, rx)) / max(1.0, abs(objective(H, g, rx))))
                    v = G @ x - h
                    if n_pos:
                        v = np.concatenate([v, -x[:n_pos]])
                    viol = max(viol, float(v.max(initial=0.0)))
            print(f"  {name:30s} {1e6 * np.median(ts):10.1f} {1e6 * np.max(ts):10.1f} {np.median(its):7.0f} "
                  f"{dx:10.2e} {dobj:12.2e} {viol:12.2e}  {bad}")
        # warm start from the previous tick's solution (the same problem sequence)
        try:
            import daqp
            ts = []
            prev = None
            for p in probs:
                H, g, G, h, n_pos = p
                bu = np.concatenate([np.full(n_pos, 1e30), h])
                bl = np.concatenate([np.zeros(n_pos), np.full(h.shape[0], -1e30)])
                kw = {} if prev is None or prev[1].shape[0] != H.shape[0] else {"dual_start": prev[1]}
                t0 = time.perf_counter()
                x, _, flag, info = daqp.solve(H, g, G, bu, bl, **kw)
                ts.append(time.perf_counter() - t0)
                prev = (x, np.asarray(info["lam"]))
            print(f"  {'daqp warm (dual_start)':30s} {1e6 * np.median(ts):10.1f} {1e6 * np.max(ts):10.1f}")
        except Exception as exc:          # pragma: no cover - benchmark only
            print(f"  daqp warm start failed: {exc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
