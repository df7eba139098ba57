"""Optimal predictive control (section 3.4, eqs. 3.136-3.149).

One-step prediction over Delta t with a second-order Taylor expansion:
    p(t+dt) = p + 1/2 (J qd + J_p (qd + qdd dt)) dt,   v(t+dt) = J_p (qd + qdd dt)
J at q, J_p at q + qd dt. Minimising
    1/2 e_p' H e_p + 1/2 e_v' R e_v + 1/2 qdd' S qdd,  R = dt^2 diag(r),  S = 4 dt^4 diag(s)
gives G qdd + K = 0 with
    G = dt^4/4 J_p' H J_p + dt^2 J_p' R J_p + S,  K = dt^2/2 J_p' H L1 + dt J_p' R L2
    L1 = p + 1/2 (J + J_p) qd dt - p*,  L2 = J_p qd - v*.
SS: outputs O1, swing heel, G1 (9) over the chain's 10 joints.
DS: outputs O1, G1 (6) driven by the 5 joints of the flat-foot leg; the other 6 command
accelerations follow from the acceleration-level loop closure Phi qdd = -gamma.
  Decision (documented in docs/conventions.md): the thesis solves the OPC for the five
  flat-leg accelerations and then the 6 x 6 closure for the pivot leg. Without a hip yaw
  joint that 6 x 6 block becomes singular as the roll angles go to zero, and the pivot
  leg's accelerations blow up. We minimise the same cost over all 11 accelerations
  subject to the closure as an equality (null-space method with a rank-revealing SVD of
  Phi): qdd = qdd_p + N z, qdd_p = Phi^+ (-gamma), N spanning null(Phi). The pivot leg's six
  joints carry a small acceleration weight s_ds_pivot; with it -> 0 and Phi regular this is
  the thesis's solution. A low-weight term (h_ds_heel) lifts the pivoting heel towards
  `gait.heel_rise`, the push-off that phase-selector rule 2/4 waits for (heel > 1 mm); the
  thesis leaves this to the loop, which near zero roll no longer determines it.
"""
from __future__ import annotations

import functools

import numpy as np

from ..dynamics.kinematics import ChainKinematics, chain_geometry, chain_kinematics
from ..gait.reference import Reference
from ..model.phases import Phase, is_double_support, phase_id
from ..model.tree import WalkerModel
from . import kernels
from .api import ACCELERATION, ControlLaw


def root_origin_from_points(model: WalkerModel, phase, points: np.ndarray) -> np.ndarray:
    """The welded foot's frame origin (its ankle) from its heel among the key points."""
    return np.asarray(points, float)[Phase.of(phase).flat_heel] + _above(model.params.a_ankle)


@functools.lru_cache(maxsize=16)
def _above(height: float) -> np.ndarray:
    """(0, 0, height), read-only: built once per walker (a small array costs ~0.5 us each tick)."""
    offset = np.array([0.0, 0.0, height])
    offset.setflags(write=False)
    return offset


def controlled_spec(model: WalkerModel, chain) -> tuple:
    """(bodies (3,), body-frame points (3, 3), rows of the stacked 9 position rows kept):
    SS: O1, swing heel, G1 (all 9 rows); DS: O1, G1, pivot heel z (7 rows). Kept in the chain's cache."""
    return chain.cache.get("controlled_spec", lambda: _build_controlled_spec(model, chain))


def _build_controlled_spec(model: WalkerModel, chain) -> tuple:
    p = model.params
    foot = Phase.of(chain.phase).swing_foot
    heel = (0.0, 0.0, -p.a_ankle)
    if chain.closed:
        bodies, local, rows = (1, 1, foot), ((0.0, 0.0, 0.0), model.bodies[1].com, heel), [0, 1, 2, 3, 4, 5, 8]
    else:
        bodies, local, rows = (1, foot, 1), ((0.0, 0.0, 0.0), heel, model.bodies[1].com), list(range(9))
    return (np.array([chain.body_index[b] for b in bodies], dtype=np.int64),
            np.array(local, dtype=float), np.array(rows, dtype=np.int64))


def controlled_points(model: WalkerModel, kin: ChainKinematics, ds: bool | None = None):
    """(positions (m,), Jacobian (m, n)): SS: O1, swing heel, G1; DS: O1, G1, pivot heel z.
    (`ds` is the chain's own: kin.chain.closed.)"""
    m, local, rows = controlled_spec(model, kin.chain)
    X = kin.points(m, local)
    J, _ = kin.batch_jacobians(m, X)
    return X.reshape(9)[rows], J.reshape(9, -1)[rows]


def loop_acceleration_terms(kin: ChainKinematics):
    """Phi (6 x n) and the right-hand side -gamma of Phi qdd = -gamma (toe welded)."""
    end = kin.chain.end
    x = kin.origin(end)
    Phi = np.vstack([kin.angular_jacobian(end), kin.point_jacobian(end, x)])
    rhs = -np.concatenate([kin.angular_bias(end), kin.point_bias(end, x)])
    return Phi, rhs


def combined_spec(model: WalkerModel, chain) -> tuple:
    """The feasible gait's outputs (gait/zmp_reference.py: SS_LABELS, DS_LABELS) as C x over body
    points: (bodies (P,), body-frame points (P, 3), C (k, 3P)). The whole-body mass centre is the
    mass-weighted mean of the bodies' mass centres (its Jacobian the same mean of theirs). Kept in the
    chain's cache."""
    return chain.cache.get("combined_spec", lambda: _build_combined_spec(model, chain, chain.closed))


def _build_combined_spec(model: WalkerModel, chain, ds: bool) -> tuple:
    p = model.params
    massive = [b for b in chain.bodies if model.bodies[b].mass > 0.0]
    total = sum(model.bodies[b].mass for b in massive)
    bodies = massive + [1, 1]
    local = [model.bodies[b].com for b in massive] + [np.zeros(3), model.bodies[1].com]
    i_o1, i_g1 = len(massive), len(massive) + 1
    if ds:
        bodies.append(chain.steps[-2].to_body)                 # the pivoting foot's heel
        local.append(np.array([0.0, 0.0, -p.a_ankle]))
    else:
        foot = chain.end
        bodies += [foot, foot, foot]
        local += [np.array([0.0, 0.0, -p.a_ankle]), np.array([p.d_foot, 0.0, -p.a_ankle]),
                  np.array([0.0, p.d_foot, -p.a_ankle])]
    P = len(bodies)
    rows = []

    def row(pairs):
        r = np.zeros(3 * P)
        for point, axis, w in pairs:
            r[3 * point + axis] += w
        rows.append(r)
    for axis in (0, 1):                                        # com.x, com.y
        row([(i, axis, model.bodies[b].mass / total) for i, b in enumerate(massive)])
    row([(i_o1, 2, 1.0)])                                      # O1.z
    for axis in (0, 1):                                        # hat.x, hat.y = G1 - O1
        row([(i_g1, axis, 1.0), (i_o1, axis, -1.0)])
    if ds:
        row([(P - 1, 2, 1.0)])                                 # heel.z (pivot heel)
    else:
        heel, toe, side = P - 3, P - 2, P - 1
        for axis in (0, 1, 2):                                 # heel.x, .y, .z
            row([(heel, axis, 1.0)])
        row([(toe, 2, 1.0), (heel, 2, -1.0)])                  # foot.pitch
        row([(side, 2, 1.0), (heel, 2, -1.0)])                 # foot.roll
    return (np.array([chain.body_index[b] for b in bodies], dtype=np.int64),
            np.array(local, dtype=float), np.array(rows))


class OptimalPredictiveController(ControlLaw):
    """Command accelerations u (12-vector) from the joint state and the references.

    A law of control/api.py whose parameters are the core config's `opc:` section. It evaluates the
    controlled points with compiled kernels over the model (the context's terms, in one call).
    `OptimalPredictiveController(model, opc, rtol)` builds one outside the loop."""

    name = "opc"
    config_section = "opc"
    command_interface = ACCELERATION

    def __init__(self, model: WalkerModel | None = None, opc: dict | None = None, rtol: float = 1e-9):
        if model is not None:
            self._set_up(model, opc, rtol)

    def configure(self, context) -> None:
        self.context = context
        self._set_up(context.model, context.parameters, context.rank_tolerance)

    def update(self, tick, t, dt, phase, state, reference) -> np.ndarray:
        return self.command(phase, state.q, state.qd, reference, state.points)

    def _set_up(self, model: WalkerModel, opc: dict, rtol: float) -> None:
        self.model = model
        self.rtol = rtol
        self.weights = {}
        for tag in ("ss", "ds"):
            self.weights[tag] = tuple(np.asarray(opc[f"{k}_{tag}"], dtype=float)
                                      for k in ("h", "r", "s"))
        self._combined: dict = {}
        self.ds_mode = str(opc.get("ds_mode", "constrained"))
        if self.ds_mode not in ("constrained", "thesis"):
            raise ValueError(f"opc.ds_mode = {self.ds_mode!r}: expected 'constrained' or 'thesis'")
        # the feasible gait's outputs (gait/zmp_reference.py), the same joint weights s
        self.weights["ss_zmp"] = (np.asarray(opc["h_ss_zmp"], dtype=float),
                                  np.asarray(opc["r_ss_zmp"], dtype=float), self.weights["ss"][2])
        self.weights["ds_zmp"] = (np.asarray(opc["h_ds_zmp"], dtype=float),
                                  np.asarray(opc["r_ds_zmp"], dtype=float),
                                  np.concatenate([self.weights["ds"][2],
                                                  np.asarray(opc["s_ds_pivot"], dtype=float)]))
        h, r, s = self.weights["ds"]
        self.weights["ds"] = (np.append(h, float(opc["h_ds_heel"])),
                              np.append(r, float(opc["r_ds_heel"])),
                              np.concatenate([s, np.asarray(opc["s_ds_pivot"], dtype=float)]))

    def _combined_args(self, ph: int) -> tuple:
        """The feasible gait's per-phase kernel arguments (active joints, geometry, output spec,
        weights, double support), built once."""
        args = self._combined.get(ph)
        if args is None:
            chain = self.model.chain(ph)
            ds = is_double_support(ph)
            args = self._combined[ph] = (
                chain.active, chain_geometry(self.model, chain).args, combined_spec(self.model, chain),
                self.weights["ds_zmp" if ds else "ss_zmp"], ds)
        return args

    def command(self, phase, q, qd, ref: Reference, points) -> np.ndarray:
        ph = phase_id(phase)
        q = np.asarray(q, float)
        qd = np.asarray(qd, float)
        dt = ref.dt
        if ref.labels[0] == "com.x":                 # the feasible gait's outputs (gait/zmp_reference.py)
            act, geo, (m, local, C), (h, r, s), ds = self._combined_args(ph)
            root = root_origin_from_points(self.model, ph, points)
            u = np.zeros(12)
            kernels.command_combined(*geo, q[act], qd[act], root, m, local, C, np.asarray(ref.p_des, dtype=float),
                                     np.asarray(ref.v_des, dtype=float), h, r, s, dt, ds, self.rtol, act, u)
            return u
        ds = is_double_support(ph)
        chain = self.model.chain(ph)
        root = root_origin_from_points(self.model, ph, points)
        h, r, s = self.weights["ds" if ds else "ss"]
        if not (ds and self.ds_mode == "thesis"):
            geo = chain_geometry(self.model, chain)
            m, local, rows = controlled_spec(self.model, chain)
            qdd = kernels.command(geo.forward, geo.is_x, geo.axes, geo.offsets, q[chain.active],
                                  qd[chain.active], root, m, local, rows,
                                  np.asarray(ref.p_des, dtype=float), np.asarray(ref.v_des, dtype=float),
                                  h, r, s, dt, ds, self.rtol)
            u = np.zeros(12)
            u[chain.active] = qdd
            return u
        kin = chain_kinematics(self.model, chain, q, qd, root)
        q_pred = q + qd * dt
        kin_p = chain_kinematics(self.model, chain, q_pred, None, root)
        p_now, J = controlled_points(self.model, kin, ds)
        _, Jp = controlled_points(self.model, kin_p, ds)
        qd_u = qd[chain.active]
        # thesis mode: 3.144-3.149 over the flat leg's five joints (O1, G1 only), then the 6 x 6
        # closure for the pivot leg
        H = h
        R = dt * dt * r
        S = 4.0 * dt ** 4 * s
        L1 = p_now + 0.5 * (J + Jp) @ qd_u * dt - ref.p_des
        L2 = Jp @ qd_u - ref.v_des
        Phi, rhs = loop_acceleration_terms(kin)
        f = slice(0, 5)
        G6 = (0.25 * dt ** 4 * (Jp[:6, f].T * H[:6]) @ Jp[:6, f]
              + dt * dt * (Jp[:6, f].T * R[:6]) @ Jp[:6, f] + np.diag(S[f]))
        K6 = (0.5 * dt * dt * (Jp[:6, f].T * H[:6]) @ L1[:6]
              + dt * (Jp[:6, f].T * R[:6]) @ L2[:6])
        qdd = np.zeros(chain.n)
        qdd[f] = -np.linalg.solve(G6, K6)
        qdd[5:] = np.linalg.solve(Phi[:, 5:], rhs - Phi[:, f] @ qdd[f])
        u = np.zeros(12)
        u[chain.active] = qdd
        return u
