"""Contact-aware torque distribution in double support (docs/contact.md, "Double-support torque
distribution").

In double support the 11 torques that realise a command acceleration u form a 6-dimensional
affine family, T = T_mn + N z (T_mn the thesis's weighted minimum norm, 3.135; N a W-orthonormal
basis of the null space of A, A N = 0, N' W N = I); z moves only the loop's internal wrench, i.e.
how the ground wrench, whose total the motion fixes, is split between the flat foot and the
pivoting toe. With w_i(z) = w0_i + Wz_i z the ground's wrench on foot i about the centre of its
support rectangle (control/contact_kernels.py) the distribution is the QP

    min_z  1/2 |z|^2 + 1/2 rho (f_z,lead(z) - s f_z,total)^2        (= 1/2 T'WT + load term + const)
    s.t.   C_i w_i(z) <= b_i            both feet's contact wrench cones (dynamics/contact.py,
                                        linearised: f_z >= f_min, friction pyramid mu/sqrt2,
                                        CoP in the rectangle, the yaw bounds as 8 rows)
           |f_z,i(z) - f_z,i(previous tick)| <= rate          load change per tick
           f_z,trail(z) <= rate * (ticks left in double support)   the trailing foot unloads in time

with s the leading foot's share from a ramp over the double support's progress (the pelvis's
advance towards the phase selector's exit point). The motion is an equality met by
construction (any z), so the QP has 6 variables. When the rows cannot all hold (the motion's
total wrench lies outside the two cones, or the rate cannot be met) the QP is solved again with
one slack per row (violations in N, penalised rho_1 |s|_1 + rho_2/2 |s|^2); `info` reports it.
"""
from __future__ import annotations

import math

import numpy as np

from ..dynamics.contact import FootGeometry
from ..dynamics.solve import stage_kernel_args

DISTRIBUTIONS = ("min_norm", "contact_qp")
SOLVERS = ("daqp", "quadprog", "proxsuite", "osqp")
NZ = 6                    # dimension of the torque family in double support (11 joints, 5 DoF)
SIDE_OF_ROOT = {10: "left", 11: "right"}


def cone_rows(X: float, Y: float, mu_force: float, mu_yaw: float, f_min: float):
    """(C (17, 6), b (17,)) with C w <= b the linear contact conditions of a rectangle of
    half-length X and half-width Y on its local wrench w = (f, tau) (dynamics/contact.py):

        f_z >= f_min;  |f_x|, |f_y| <= mu_force f_z;  |tau_x| <= Y f_z, |tau_y| <= X f_z;
        -mu_yaw (X+Y) f_z + |Y f_x - mu_yaw tau_x| + |X f_y - mu_yaw tau_y| <= tau_z
        tau_z <= mu_yaw (X+Y) f_z - |Y f_x + mu_yaw tau_x| - |X f_y + mu_yaw tau_y|

    each |a| + |b| <= c as its 4 sign combinations. Every row is divided by its moment arm
    (Y, X, mu_yaw (X + Y)), so a row's excess is a force [N] (the slack's unit)."""
    rows, rhs = [], []

    def add(c, b, scale=1.0):
        rows.append(np.asarray(c, float) / scale)
        rhs.append(b / scale)

    add([0, 0, -1, 0, 0, 0], -f_min)
    for sgn in (1.0, -1.0):
        add([sgn, 0, -mu_force, 0, 0, 0], 0.0)
        add([0, sgn, -mu_force, 0, 0, 0], 0.0)
    for sgn in (1.0, -1.0):
        add([0, 0, -Y, sgn, 0, 0], 0.0, Y)
        add([0, 0, -X, 0, sgn, 0], 0.0, X)
    arm = mu_yaw * (X + Y)
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            # tau_min <= tau_z:  s1 (Y fx - mu tx) + s2 (X fy - mu ty) - arm fz - tz <= 0
            add([s1 * Y, s2 * X, -arm, -s1 * mu_yaw, -s2 * mu_yaw, -1.0], 0.0, arm)
            # tau_z <= tau_max:  s1 (Y fx + mu tx) + s2 (X fy + mu ty) - arm fz + tz <= 0
            add([s1 * Y, s2 * X, -arm, s1 * mu_yaw, s2 * mu_yaw, 1.0], 0.0, arm)
    return np.ascontiguousarray(np.array(rows)), np.array(rhs)


# --- QP solvers: min 1/2 x'Hx + g'x s.t. G x <= h, x[:n_pos] >= 0 -----------------------------
# Each returns (solved, x, iterations); `solved` False when the solver reports infeasibility or
# fails. A few lines per solver so the benchmark (scripts/bench_ds_qp.py) compares them on the
# same problems; `contact_qp.solver` picks one.
_INF = 1e30


class DaqpSolver:
    name = "daqp"

    def __init__(self):
        import daqp
        self._solve = daqp.solve

    def solve(self, H, g, G, h, n_pos=0):
        nb = n_pos
        bu = np.concatenate([np.full(nb, _INF), h]) if nb else h
        bl = np.concatenate([np.zeros(nb), np.full(h.shape[0], -_INF)]) if nb else np.full(h.shape[0], -_INF)
        x, _, flag, info = self._solve(H, g, G, bu, bl)
        return flag >= 1, np.asarray(x), int(info["iterations"])


class QuadprogSolver:
    name = "quadprog"

    def __init__(self):
        import quadprog
        self._solve = quadprog.solve_qp

    def solve(self, H, g, G, h, n_pos=0):
        C = -G
        b = -h
        if n_pos:
            E = np.zeros((n_pos, H.shape[0]))
            E[np.arange(n_pos), np.arange(n_pos)] = 1.0
            C = np.vstack([E, C])
            b = np.concatenate([np.zeros(n_pos), b])
        try:
            x, _, _, iters, _, _ = self._solve(H, -g, np.ascontiguousarray(C.T), b, 0)
        except ValueError:               # "constraints are inconsistent, no solution"
            return False, np.zeros(H.shape[0]), 0
        return True, x, int(iters[0])


class ProxsuiteSolver:
    name = "proxsuite"

    def __init__(self, eps_abs: float = 1e-9):
        from proxsuite import proxqp
        self._proxqp = proxqp
        self.eps_abs = eps_abs
        self._qps = {}

    def solve(self, H, g, G, h, n_pos=0):
        proxqp = self._proxqp
        n, m = H.shape[0], G.shape[0]
        key = (n, m, n_pos)
        l = np.full(m, -_INF)
        qp = self._qps.get(key)
        lb = np.concatenate([np.zeros(n_pos), np.full(n - n_pos, -_INF)]) if n_pos else None
        ub = np.full(n, _INF) if n_pos else None
        if qp is None:
            qp = proxqp.dense.QP(n, 0, m, bool(n_pos))
            qp.settings.eps_abs = self.eps_abs
            qp.settings.eps_rel = 0.0
            qp.settings.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
            if n_pos:
                qp.init(H, g, None, None, G, l, h, lb, ub)
            else:
                qp.init(H, g, None, None, G, l, h)
            self._qps[key] = qp
        elif n_pos:
            qp.update(H, g, None, None, G, l, h, lb, ub)
        else:
            qp.update(H, g, None, None, G, l, h)
        qp.solve()
        ok = qp.results.info.status == proxqp.PROXQP_SOLVED
        if ok:
            viol = G @ qp.results.x - h
            ok = float(viol.max(initial=0.0)) < 1e-6
        return ok, qp.results.x.copy(), int(qp.results.info.iter)


class OsqpSolver:
    name = "osqp"

    def __init__(self, eps: float = 1e-9):
        import osqp
        import scipy.sparse as sp
        self._osqp = osqp
        self._sp = sp
        self.eps = eps

    def solve(self, H, g, G, h, n_pos=0):
        sp = self._sp
        n = H.shape[0]
        A = G
        lo = np.full(G.shape[0], -np.inf)
        up = h
        if n_pos:
            E = np.zeros((n_pos, n))
            E[np.arange(n_pos), np.arange(n_pos)] = 1.0
            A = np.vstack([E, G])
            lo = np.concatenate([np.zeros(n_pos), lo])
            up = np.concatenate([np.full(n_pos, np.inf), up])
        prob = self._osqp.OSQP()
        prob.setup(sp.csc_matrix(np.triu(H)), g, sp.csc_matrix(A), lo, up, verbose=False,
                   eps_abs=self.eps, eps_rel=self.eps, polishing=True, max_iter=20000)
        res = prob.solve()
        ok = res.info.status_val in (1, 2)          # solved, solved inaccurate
        return ok, np.asarray(res.x), int(res.info.iter)


def make_solver(name: str):
    table = {"daqp": DaqpSolver, "quadprog": QuadprogSolver, "proxsuite": ProxsuiteSolver,
             "osqp": OsqpSolver}
    if name not in table:
        raise ValueError(f"computed_torque.contact_qp.solver: expected one of {SOLVERS}, got {name!r}")
    return table[name]()


class _ChainConstants:
    """What does not change between ticks for one double-support chain."""

    def __init__(self, model, chain, geometry: FootGeometry, qp: dict, mu: float, f_min: float):
        self.args = stage_kernel_args(model, chain)
        geo, ne, moments_args, ground_args, sides, origin = self.args
        self.flat_side, self.toe_side = sides
        cx, X, Y = geometry.sole()
        self.flat_centre = np.array([cx, 0.0, 0.0])           # the welded heel is at the origin
        tcx, tX, tY = geometry.toe_pad()
        self.toe_cx = tcx - geometry.heel_to_toe_joint        # from the toe joint
        margin = float(qp["cop_margin"])
        mu_force = float(qp["friction_fraction"]) * mu / math.sqrt(2.0)   # pyramid inside the cone
        mu_yaw = float(qp["friction_fraction"]) * mu
        fmin = float(qp["normal_force_factor"]) * f_min
        self.C_flat, self.b_flat = cone_rows(X - margin, Y - margin, mu_force, mu_yaw, fmin)
        self.C_toe, self.b_toe = cone_rows(tX - margin, tY - margin, mu_force, mu_yaw, fmin)
        self.o1_index = int(chain.body_index[1])
        self.rows = 6 * len(chain.moving_bodies)
        self.act = chain.active
        self.foot_mg = ground_args[3]


class ContactDistribution:
    """The double-support QP of the module docstring, one call per tick (`torques`), with the
    little state the ramp and the rate bound need (the previous tick's loads, the DS entry)."""

    def __init__(self, model, qp: dict, contact: dict, dt: float, heel_o1_distance: float):
        from . import contact_kernels            # numba JIT: only when the QP is configured
        self._kernel = contact_kernels.ds_problem
        p = model.params
        self.model = model
        self.weight = p.weight
        self.geometry = FootGeometry.from_config(p.d_foot, p.height, contact)
        self.mu = float(contact["mu"])
        self.f_min = float(contact["min_normal_force"]) * p.weight
        self.qp = dict(qp)
        self.rho = float(qp["load_weight"])
        self.rate = float(qp["max_load_rate"]) * p.weight
        self.rho_slack = (float(qp["slack_weight"][0]), float(qp["slack_weight"][1]))
        self.load_priority = float(qp["load_priority"])
        self.dt = float(dt)
        self.exit_x = -float(heel_o1_distance)               # O1's x at the DS exit (heel at 0)
        self.solver = make_solver(str(qp["solver"]))
        self._chains: dict = {}
        self.reset()

    def reset(self) -> None:
        self._loads = {}                 # side -> normal force of the previous tick [N]
        self._ds_phase = None            # the double-support phase in progress
        self._entry_x = 0.0
        self._entry_share = 0.0
        self.info = {}                   # the last tick: status, slack, iterations, target
        self.slack_ticks = 0
        self.ds_ticks = 0

    def _constants(self, chain) -> _ChainConstants:
        cc = self._chains.get(chain.phase)
        if cc is None:
            cc = self._chains[chain.phase] = _ChainConstants(self.model, chain, self.geometry, self.qp,
                                                            self.mu, self.f_min)
        return cc

    def single_support(self, side: str, normal_force: float) -> None:
        """Called every single-support tick with the stance foot's normal force (the load the
        next double support's trailing foot starts from)."""
        self._loads = {side: float(normal_force)}
        self._ds_phase = None

    def problem(self, chain, q_a, qd_a, u_a, w_a, rtol):
        """The kernel's problem at the chain's state (see contact_kernels.ds_problem)."""
        cc = self._constants(chain)
        geo, ne, moments_args, ground_args, _, origin = cc.args
        return cc, self._kernel(geo, ne, moments_args, ground_args, q_a, qd_a, origin,
                                self.model.params.gravity, cc.rows, cc.act, u_a, w_a, rtol,
                                cc.flat_centre, cc.toe_cx, cc.o1_index, cc.C_flat, cc.b_flat,
                                cc.C_toe, cc.b_toe)

    def torques(self, chain, q_a, qd_a, u_a, w_a, rtol):
        """The chain's torques (n,) for the command u_a, or None when the problem is singular
        (zero roll: the caller's minimum-norm path decides)."""
        cc, (ok, T_mn, N, w0, Wz, G, h, o1) = self.problem(chain, q_a, qd_a, u_a, w_a, rtol)
        if not ok:
            self.info = {"status": "singular"}
            self._loads = {}
            return None
        lead, trail = cc.flat_side, cc.toe_side
        total = w0[0, 2] + w0[1, 2]
        x, xd = float(o1[0]), float(o1[1])
        if self._ds_phase != chain.phase:            # first tick of this double support
            self._ds_phase = chain.phase
            self._entry_x = x
            # a normal entry: the leading foot has just landed (no load); the run's first tick
            # starts from the minimum-norm split (nothing to continue from)
            self._entry_share = 0.0 if self._loads else min(max(w0[0, 2] / total, 0.0), 1.0)
        span = self.exit_x - self._entry_x
        x_next = x + xd * self.dt
        progress = 1.0 if span <= 1e-9 else min(max((x_next - self._entry_x) / span, 0.0), 1.0)
        share = self._entry_share + (1.0 - self._entry_share) * progress
        target = share * total
        # cost 1/2 |z|^2 + rho/2 (a'z + b)^2, a'z + b = lead load - target
        a = Wz[0, 2]
        b = w0[0, 2] - target
        H = np.eye(NZ) + self.rho * np.outer(a, a)
        g = self.rho * b * a
        extra_G, extra_h = [], []
        for side, f in ((lead, 0), (trail, 1)):
            prev = self._loads.get(side, 0.0 if (side == lead and self._loads) else None)
            if prev is None:
                continue
            extra_G += [Wz[f, 2], -Wz[f, 2]]
            extra_h += [prev + self.rate - w0[f, 2], self.rate - prev + w0[f, 2]]
        if xd > 1e-6:                                 # unload the trailing foot before the exit
            left = max(1.0, math.ceil((self.exit_x - x) / (xd * self.dt)))
            extra_G.append(Wz[1, 2])
            extra_h.append(self.rate * left - w0[1, 2])
        if extra_G:
            G = np.vstack([G, np.array(extra_G)])
            h = np.concatenate([h, np.array(extra_h)])
        solved, z, iters = self.solver.solve(H, g, G, h)
        slack = 0.0
        if not solved:
            z, slack, iters2 = self._elastic(H, g, G, h, G.shape[0] - len(extra_G))
            iters += iters2
            self.slack_ticks += 1
        self.ds_ticks += 1
        T = T_mn + N @ z
        loads = w0[:, 2] + Wz[:, 2, :] @ z
        self._loads = {lead: float(loads[0]), trail: float(loads[1])}
        self.info = {"status": "slack" if slack > 0.0 else "ok", "slack": slack, "iterations": iters,
                     "target": target, "progress": progress, "loads": (float(loads[0]), float(loads[1]))}
        return T

    def _elastic(self, H, g, G, h, n_cone):
        """min 1/2 z'Hz + g'z + sum_i p_i (rho1 s_i + rho2/2 s_i^2), G z - s <= h, s >= 0
        (x = [s; z]); p_i = 1 on the first n_cone rows (the contact cones), load_priority on the
        load rows after them: those can always hold together (the split is free), so the cones
        give way first and their slack shows how far the motion is from feasible.
        Returns (z, largest slack [N], iterations)."""
        m = G.shape[0]
        r1, r2 = self.rho_slack
        pri = np.ones(m)
        pri[n_cone:] = self.load_priority
        He = np.zeros((m + NZ, m + NZ))
        He[np.arange(m), np.arange(m)] = r2 * pri
        He[m:, m:] = H
        ge = np.concatenate([r1 * pri, g])
        Ge = np.hstack([-np.eye(m), G])
        solved, xe, iters = self.solver.solve(He, ge, Ge, h, n_pos=m)
        if not solved:
            raise FloatingPointError("double-support contact QP: the elastic problem failed")
        return xe[m:], float(max(xe[:m].max(), 0.0)), iters
