#!/usr/bin/env python3
"""Cost of the double-support contact QP (computed_torque.distribution: contact_qp).

    PYTHONPATH=.:/work/pylib-dsqp python scripts/bench_ds_qp.py [--cycles 2] [--repeats 20] [key:=value ...]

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
from humanoid_gait.model.names import is_double_support  # noqa: E402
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
    """Per-tick wall times (s) by tick type and (for contact_qp) the torque stage's DS times."""
    st = build_stages(cfg)
    if recorder is not None:
        recorder.inner = st.torque.distribution.solver
        st.torque.distribution.solver = recorder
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
    return times, torque_ds, st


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
    ap.add_argument("overrides", nargs="*")
    a = ap.parse_args(argv)
    ov = dict(parse_override(o) for o in a.overrides)
    base = load_config(None, {**ov, "computed_torque.distribution": "min_norm"})
    qp = load_config(None, {**ov, "computed_torque.distribution": "contact_qp"})
    run(qp, 1)                                     # compile / load the kernels
    rec = Recorder(None)
    t_qp, torque_ds, st = run(qp, a.cycles, rec)
    t_mn, torque_ds_mn, _ = run(base, a.cycles)
    d = st.torque.distribution
    med = lambda v: 1e3 * float(np.median(v)) if v else float("nan")   # noqa: E731
    mean = lambda v: 1e3 * float(np.mean(v)) if v else float("nan")    # noqa: E731
    print(f"in-process tick [ms]   {'':10s} {'SS median':>10s} {'DS median':>10s} {'DS mean':>9s} {'all mean':>9s} {'x real time':>11s}")
    for label, t in (("min_norm", t_mn), ("contact_qp", t_qp)):
        allt = t["SS"] + t["DS"]
        print(f"  {label:30s} {med(t['SS']):10.3f} {med(t['DS']):10.3f} {mean(t['DS']):9.3f} {mean(allt):9.3f} "
              f"{10.0 / mean(allt):11.0f}")
    print(f"computed torque, DS tick [ms]: min_norm {med(torque_ds_mn):.3f}, contact_qp {med(torque_ds):.3f} "
          f"(median), {mean(torque_ds):.3f} (mean)")
    # the problem build alone
    chain = st.model.chain(st.plant.phase if is_double_support(st.plant.phase) else 0)
    act = chain.active
    rng = np.random.default_rng(0)
    q = st.plant.q if is_double_support(st.plant.phase) else None
    if q is not None:
        w = st.torque.weighting(st.plant.qd)
        u = np.zeros(12)
        args = (chain, st.plant.q[act], st.plant.qd[act], u[act], w[act], st.torque.rtol)
        d.problem(*args)
        t0 = time.perf_counter()
        for _ in range(200):
            d.problem(*args)
        print(f"problem build (kernel contact_kernels.ds_problem): {(time.perf_counter() - t0) / 200 * 1e3:.3f} ms")
    hard = [p for p in rec.problems if p[4] == 0]
    elastic = [p for p in rec.problems if p[4] > 0]
    print(f"DS ticks {d.ds_ticks}, with slack {d.slack_ticks}; problems: {len(hard)} hard "
          f"({hard[0][2].shape if hard else '-'}), {len(elastic)} elastic ({elastic[0][2].shape if elastic else '-'})")
    cands = solvers()
    ref = cands["daqp"]
    for kind, probs in (("hard", hard), ("elastic", elastic)):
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
