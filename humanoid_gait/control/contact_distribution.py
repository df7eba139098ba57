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
           f_z,trail(z) <= exit_load + rate * (ticks left after this one)   unloads in time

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
from ..dynamics.newton_euler import chain_layout
from ..dynamics.solve import stage_kernel_args
from ..model.phases import Phase

DISTRIBUTIONS = ("min_norm", "contact_qp")
SOLVERS = ("daqp", "quadprog", "proxsuite", "osqp")
NZ = 6                    # dimension of the torque family in double support (11 joints, 5 DoF)
SIDE_OF_ROOT = {10: "left", 11: "right"}


# the rows of cone_rows by condition (the elastic problem's slack groups)
CONE_GROUPS = np.array([0, 1, 1, 1, 1, 2, 3, 2, 3] + [4] * 8)
GROUP_NAMES = ("normal_force", "friction", "cop_across", "cop_along", "yaw")


def cone_rows(X: float, Y: float, mu_force: float, mu_yaw: float, f_min: float, arm: float = 1.0):
    """(C (17, 6), b (17,)) with C w <= b the linear contact conditions of a rectangle of
    half-length X and half-width Y on its local wrench w = (f, tau) (dynamics/contact.py):

        f_z >= f_min;  |f_x|, |f_y| <= mu_force f_z;  |tau_x| <= Y f_z, |tau_y| <= X f_z;
        -mu_yaw (X+Y) f_z + |Y f_x - mu_yaw tau_x| + |X f_y - mu_yaw tau_y| <= tau_z
        tau_z <= mu_yaw (X+Y) f_z - |Y f_x + mu_yaw tau_x| - |X f_y + mu_yaw tau_y|

    each |a| + |b| <= c as its 4 sign combinations. The moment rows (CoP, yaw) are divided by
    `arm` [m], the same for both feet, so every row's excess is a force [N] (the slack's unit) and
    an excess moment costs the same on either foot: the elastic solve then measures how far the
    motion's total wrench is from the two cones, instead of shifting moment to the larger sole."""
    rows, rhs = [], []

    def add(c, b, scale=1.0):
        rows.append(np.asarray(c, float) / scale)
        rhs.append(b / scale)

    add([0, 0, -1, 0, 0, 0], -f_min)
    for sgn in (1.0, -1.0):
        add([sgn, 0, -mu_force, 0, 0, 0], 0.0)
        add([0, sgn, -mu_force, 0, 0, 0], 0.0)
    for sgn in (1.0, -1.0):
        add([0, 0, -Y, sgn, 0, 0], 0.0, arm)
        add([0, 0, -X, 0, sgn, 0], 0.0, arm)
    yaw_arm = mu_yaw * (X + Y)
    for s1 in (1.0, -1.0):
        for s2 in (1.0, -1.0):
            # tau_min <= tau_z:  s1 (Y fx - mu tx) + s2 (X fy - mu ty) - arm fz - tz <= 0
            add([s1 * Y, s2 * X, -yaw_arm, -s1 * mu_yaw, -s2 * mu_yaw, -1.0], 0.0, arm)
            # tau_z <= tau_max:  s1 (Y fx + mu tx) + s2 (X fy + mu ty) - arm fz + tz <= 0
            add([s1 * Y, s2 * X, -yaw_arm, s1 * mu_yaw, s2 * mu_yaw, 1.0], 0.0, arm)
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
        self._daqp = daqp
        self._solve = daqp.solve
        self._bounds = {}                               # (n_pos, m) -> (upper, lower) buffers
        self._models = {}                               # G's shape -> a daqp.Model, warm

    def solve(self, H, g, G, h, n_pos=0):
        if not n_pos:
            # one workspace per problem shape, started from the last solve's active set: the next
            # tick's problem is nearly the same (about half the iterations of a cold start)
            model = self._models.get(G.shape)
            if model is None:
                model = self._models[G.shape] = self._daqp.Model()
                model.setup(H, g, G, h)
            else:
                model.update(H=H, f=g, A=G, bupper=h)
            x, _, flag, info = model.solve()
            if flag < 1:
                del self._models[G.shape]                   # a failed solve's state is not reused
            return flag >= 1, np.asarray(x), int(info["iterations"])
        m = h.shape[0]                                  # simple bounds s >= 0 come first
        bounds = self._bounds.get((n_pos, m))
        if bounds is None:
            bounds = self._bounds[(n_pos, m)] = (
                np.concatenate([np.full(n_pos, _INF), np.zeros(m)]),
                np.concatenate([np.zeros(n_pos), np.full(m, -_INF)]))
        bu, bl = bounds
        bu[n_pos:] = h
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
    try:
        return table[name]()
    except ImportError as exc:
        raise ImportError(f"computed_torque.distribution: contact_qp with solver {name!r} needs the "
                          f"package ({exc}); pinned: daqp==0.11.0 (requirements.txt)") from exc


def toe_to_flat_order(model, chain) -> tuple:
    """The body-by-body elimination of contact_kernels._toe_wrench_family for a double-support
    chain (serial: every moving body between two joints): (order_rows (6,): each body's first
    Newton-Euler row, from the pivoting toe's body to the flat foot's neighbour; order_cols (6, 6):
    the unknowns of each body's joint nearer the flat foot, indices into x = [reactions; torques];
    free_cols (6,): the toe joint's unknowns). A joint's unknowns are its force (3), its constraint
    moments and its torques (3 together)."""
    lay = chain_layout(model, chain)
    r = lay.n_react
    act_pos = {int(k): i for i, k in enumerate(chain.active)}

    def unknowns(ij: int) -> list[int]:
        jt = chain.joints[ij]
        fs, ms = lay.slices[jt.name]
        cols = list(range(fs.start, fs.stop)) + list(range(ms.start, ms.stop))
        cols += [r + act_pos[k - 2] for k in jt.thetas]
        if len(cols) != 6:
            raise ValueError(f"joint {jt.name}: {len(cols)} unknowns, expected 6")
        return cols

    joints_of = {}
    for r0, ij, _s, *_ in lay.incidence:
        joints_of.setdefault(r0, []).append(ij)
    toe = stage_kernel_args(model, chain)[3][4]                 # ground_args: the toe joint
    order_rows, order_cols, done = [], [], toe
    remaining = dict(joints_of)
    while remaining:
        r0 = next((row for row, js in remaining.items() if done in js), None)
        if r0 is None or len(remaining[r0]) != 2:
            raise ValueError("the double-support chain is not serial")
        nxt = [j for j in remaining.pop(r0) if j != done][0]
        order_rows.append(r0)
        order_cols.append(unknowns(nxt))
        done = nxt
    i64 = np.int64
    return (np.array(order_rows, dtype=i64), np.array(order_cols, dtype=i64),
            np.array(unknowns(toe), dtype=i64))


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
        self.C_flat, self.b_flat = cone_rows(X - margin, Y - margin, mu_force, mu_yaw, fmin, X)
        self.C_toe, self.b_toe = cone_rows(tX - margin, tY - margin, mu_force, mu_yaw, fmin, X)
        # while its heel is still down the pivoting foot stands on its whole sole (the plant's rule,
        # dynamics/contact.pivot_on_sole): the flat foot's rows about the sole's centre, from the toe joint
        self.sole_cx = cx - geometry.heel_to_toe_joint
        self.pivot_foot = int(chain.body_index[Phase.of(chain.phase).swing_foot])
        self.heel_local = np.array([0.0, 0.0, -model.params.a_ankle])     # the heel in the foot's frame
        self.o1_index = int(chain.body_index[1])
        self.rows = 6 * len(chain.moving_bodies)
        self.act = chain.active
        self.order_rows, self.order_cols, self.free_cols = toe_to_flat_order(model, chain)
        # ds_qp's outputs, filled each tick: T_mn, N, H, g, G, h (room for the most rows: both
        # feet's, the rate bounds and the trailing foot's funnel), load0, load_z
        n, m = chain.n, self.C_flat.shape[0] + max(self.C_flat.shape[0], self.C_toe.shape[0]) + 5
        self.qp_out = (np.empty(n), np.empty((n, 6)), np.empty((6, 6)), np.empty(6), np.empty((m, 6)),
                       np.empty(m), np.empty(2), np.empty((2, 6)))


class ContactDistribution:
    """The double-support QP of the module docstring, one call per tick (`torques`), with the
    little state the ramp and the rate bound need (the previous tick's loads, the DS entry)."""

    def __init__(self, model, qp: dict, contact: dict, dt: float, heel_o1_distance: float):
        from . import contact_kernels            # numba JIT: only when the QP is configured
        self._kernel = contact_kernels.ds_problem
        self._qp_kernel = contact_kernels.ds_qp
        self._elastic_kernel = contact_kernels.elastic_problem
        self._groups: dict = {}
        self._names: dict = {}
        p = model.params
        self.model = model
        self.weight = p.weight
        self.geometry = FootGeometry.from_config(p.d_foot, p.height, contact)
        self.mu = float(contact["mu"])
        self.f_min = float(contact["min_normal_force"]) * p.weight
        self.qp = dict(qp)
        self.rho = float(qp["load_weight"])
        self.rho_elastic = float(qp["load_weight_elastic"])
        self.rate = float(qp["max_load_rate"]) * p.weight
        self.exit_load = float(qp["exit_load"]) * p.weight
        self.rho_slack = (float(qp["slack_weight"][0]), float(qp["slack_weight"][1]))
        self.load_priority = float(qp["load_priority"])
        self.dt = float(dt)
        self.exit_x = -float(heel_o1_distance)               # O1's x at the DS exit (heel at 0)
        self.solver = make_solver(str(qp["solver"]))
        self._cone_groups = np.concatenate([CONE_GROUPS, CONE_GROUPS + len(GROUP_NAMES)])
        self._n_cone_groups = 2 * len(GROUP_NAMES)
        self._normal_rows = np.array([0, 17])         # each foot's -f_z <= -f_min (cone_rows' first row)
        self.slack_groups = np.zeros(0)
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

    @staticmethod
    def _pivot_rows(cc, pivot_on_sole: bool):
        """(centre from the toe joint [m], C, b) of the pivoting foot's support: its sole or its toe pad."""
        return (cc.sole_cx, cc.C_flat, cc.b_flat) if pivot_on_sole else (cc.toe_cx, cc.C_toe, cc.b_toe)

    def problem(self, chain, q_a, qd_a, u_a, w_a, rtol, pivot_on_sole: bool = False):
        """The kernel's problem at the chain's state (see contact_kernels.ds_problem)."""
        cc = self._constants(chain)
        geo, ne, moments_args, ground_args, _, origin = cc.args
        toe_cx, C_toe, b_toe = self._pivot_rows(cc, pivot_on_sole)
        return cc, self._kernel(geo, ne, moments_args, ground_args, q_a, qd_a, origin,
                                self.model.params.gravity, cc.rows, cc.act, u_a, w_a, rtol,
                                cc.flat_centre, toe_cx, cc.o1_index, cc.C_flat, cc.b_flat,
                                C_toe, b_toe, cc.order_rows, cc.order_cols, cc.free_cols)

    def torques(self, chain, q_a, qd_a, u_a, w_a, rtol, pivot_on_sole: bool = False,
                heel_contact_height: float | None = None):
        """The chain's torques (n,) for the command u_a, or None when the problem is singular
        (zero roll: the caller's minimum-norm path decides). pivot_on_sole: the pivoting foot's heel
        is still on the ground, so its support is the whole sole (else its toe pad); with
        heel_contact_height [m] given, the kernel decides that at this state by
        dynamics/contact.pivot_on_sole (the plant's rule) instead."""
        cc = self._constants(chain)
        geo, ne, moments_args, ground_args, _, origin = cc.args
        if heel_contact_height is None:
            mode, height = int(bool(pivot_on_sole)), 0.0
        else:
            mode, height = 2, float(heel_contact_height)
        lead, trail = cc.flat_side, cc.toe_side
        loads = self._loads
        entry = self._ds_phase != chain.phase        # the first tick of this double support
        if entry:
            # a normal entry: the leading foot has just landed (no load before); the run's first
            # tick (nothing to continue from) starts from the minimum-norm split
            prev_lead = 0.0 if loads else math.nan
            entry_x, entry_share = math.nan, (0.0 if loads else -1.0)
        else:
            prev_lead = loads.get(lead, math.nan)
            entry_x, entry_share = self._entry_x, self._entry_share
        (ok, m, n_cone, entry_x, entry_share, progress,
         target, on_sole) = self._qp_kernel(geo, ne, moments_args, ground_args, q_a, qd_a, origin,
                                            self.model.params.gravity, cc.rows, cc.act, u_a, w_a, rtol,
                                            cc.flat_centre, cc.o1_index, cc.C_flat, cc.b_flat, cc.sole_cx,
                                            cc.C_toe, cc.b_toe, cc.toe_cx, cc.pivot_foot, cc.heel_local,
                                            mode, height, cc.order_rows, cc.order_cols, cc.free_cols,
                                            entry_x, entry_share, self.exit_x, self.dt,
                                            self.rho, self.rate, self.exit_load, prev_lead,
                                            loads.get(trail, math.nan), *cc.qp_out)
        T_mn, N, H, g, G, h, load0, load_z = cc.qp_out
        G, h = G[:m], h[:m]
        if not ok:
            self.info = {"status": "singular"}
            self._loads = {}
            return None
        if entry:
            self._ds_phase, self._entry_x, self._entry_share = chain.phase, entry_x, entry_share
        solved, z, iters = self.solver.solve(H, g, G, h)
        slack = 0.0
        if not solved:
            z, slack, iters2 = self._elastic(H, g, G, h, n_cone)
            iters += iters2
            self.slack_ticks += 1
        self.ds_ticks += 1
        f = load0 + load_z @ z
        self._loads = {lead: float(f[0]), trail: float(f[1])}
        self.info = {"status": "slack" if slack > 0.0 else "ok", "slack": slack, "iterations": iters,
                     "target": target, "progress": progress, "loads": (float(f[0]), float(f[1])),
                     "pivot_on_sole": bool(on_sole)}
        if slack > 0.0:
            self.info["slack_by"] = self.slack_report(lead, trail)
        return T_mn + N @ z

    def slack_report(self, lead: str, trail: str) -> dict:
        """'side.condition' (or 'load.k') -> slack [N] of every group the last elastic solve used."""
        k = len(self.slack_groups)
        names = self._names.get((lead, k))
        if names is None:
            names = [f"{side}.{c}" for side in (lead, trail) for c in GROUP_NAMES]
            names += [f"load.{i}" for i in range(k - len(names))]
            self._names[(lead, k)] = names
        return {names[i]: float(self.slack_groups[i]) for i in np.flatnonzero(self.slack_groups > 1e-9)}

    def _elastic(self, H, g, G, h, n_cone):
        """min 1/2 z'Hz + g'z + sum_k p_k (rho1 s_k + rho2/2 s_k^2), G_k z - s_k <= h_k, s >= 0
        (x = [s; z]): one slack s_k [N] per group of rows (CONE_GROUPS: per foot the minimum load,
        friction, CoP along, CoP across and yaw; then each load row), i.e. the largest excess
        in the group. p_k = 1 for the contact rows, load_priority for the load rows after them:
        those can always hold together (the split is free), so the cones give way first and
        their slack shows how far the motion is from feasible. Returns (z, largest slack [N],
        iterations); `slack_groups` keeps every group's slack."""
        m = G.shape[0]
        groups = self._groups.get(m)
        if groups is None:               # the contact rows' groups, then one per load row
            groups = self._groups[m] = np.concatenate(
                [self._cone_groups, np.arange(m - n_cone) + self._n_cone_groups]).astype(np.int64)
        # the load term with its elastic weight: when the motion leaves the cones, following
        # the ramp closely must not be bought with larger cone violations (the rate rows stay)
        f = self.rho_elastic / self.rho if self.rho > 0.0 else 0.0
        He, ge, Ge, k = self._elastic_kernel(H, g, G, h, groups, self._n_cone_groups, self.rho_slack[0],
                                             self.rho_slack[1], self.load_priority, f)
        # the ground never pulls: each foot's minimum load (its first cone row, -f_z <= -f_min) stays
        # hard; the split between the feet is free and the total is ~1 BW, so it always holds
        rows = self._normal_rows
        hard = np.zeros((len(rows), Ge.shape[1]))
        hard[:, k:] = G[rows]
        Ge = np.vstack([Ge, hard])
        h = np.concatenate([h, h[rows]])
        solved, xe, iters = self.solver.solve(He, ge, Ge, h, n_pos=k)
        if not solved:
            raise FloatingPointError("double-support contact QP: the elastic problem failed")
        self.slack_groups = np.maximum(xe[:k], 0.0)
        return xe[k:], float(self.slack_groups.max()), iters
