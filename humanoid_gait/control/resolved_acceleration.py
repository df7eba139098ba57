"""Resolved-acceleration control: task-space PD on O1, G1 and the swing heel.

A second control law with the OPC's contract (control/opc.py): joint state, phase, the
Reference and the key points in, command accelerations u (12,) out.

Task accelerations. For each controlled point p (SS: O1, swing heel, G1; DS: O1, G1 and the
pivot heel's height, as the OPC)

    a_des = a_ff + Kp (p_ref - p) + Kd (v_ref - v).

Timing. The Reference holds p*, v* for t + Delta t (the OPC's prediction range), not for t.
We move it back to the tick time with the reference's own acceleration a_ff (constant over
Delta t):

    v_ref(t) = v*(t+dt) - a_ff dt,    p_ref(t) = p*(t+dt) - v*(t+dt) dt + 1/2 a_ff dt^2,

exact for references that are quadratic over Delta t. a_ff is the backward difference of v*
between consecutive ticks of the same phase and prediction range, divided by the tick period
(shifting a signal in time does not change its derivative; the O(dt jerk) lead is accepted).
On the first tick of a phase there is no history and a_ff = 0; the references start where
the walker is and blend in (gait/reference.py), so the gap is small.

Joint accelerations. With the task Jacobian J (rows of the controlled points over the chain's
joints), its bias Jdot qd, task weights W = diag(w) and an SVD of A = W^1/2 J N,

    qdd = qdd_p + N z,    z = A^+_lambda W^1/2 (a_des - Jdot qd - J qdd_p) + N_A N' qdd_post
    A^+_lambda = V diag(sigma / (sigma^2 + lambda^2)) U',  N_A = V diag(lambda^2 / (sigma^2 + lambda^2)) V'

(a damped pseudo-inverse and its matching damped null-space projector, N_A = I - A^+_lambda A).
O1 and G1 are both on the HAT and |G1 - O1| = c1, so their six rows have rank 5 at best: the
damping makes that structural singularity harmless. The posture term
qdd_post = Kp_q (q_start - q) - Kd_q qd, q_start the joint angles at the phase's first tick,
only acts in the task null space (SS: the swing foot's pitch and roll, which no task fixes).

SS: N = I, qdd_p = 0 (10 joints, 9 task rows).
DS: the acceleration-level loop closure Phi qdd = -gamma holds exactly, as in the OPC:
qdd_p = Phi^+ (-gamma) by a rank-revealing SVD, N spans null(Phi). The pivot heel's height has
a low weight (w_ds's last entry): it is the push-off that phase-selector rules 2/4 need
(heel > 1 mm), which the loop alone no longer determines near zero roll (opc.py's docstring).
"""
from __future__ import annotations

import numpy as np

from ..gait.reference import Reference
from ..model.phases import is_double_support, phase_id
from ..model.tree import WalkerModel
from .api import ACCELERATION, ControlLaw, ControlState

SECTION = "resolved_acceleration"

DEFAULTS = {
    # Task order SS: O1 xyz, swing heel xyz, G1 xyz; DS: O1 xyz, G1 xyz, pivot heel z.
    "kp_ss": [900.0, 900.0, 900.0, 2500.0, 2500.0, 2500.0, 900.0, 900.0, 900.0],   # [1/s^2]
    "kd_ss": [60.0, 60.0, 60.0, 100.0, 100.0, 100.0, 60.0, 60.0, 60.0],           # [1/s]
    "w_ss": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0],                     # task weights
    "kp_ds": [400.0, 400.0, 400.0, 400.0, 400.0, 400.0, 400.0],
    "kd_ds": [40.0, 40.0, 40.0, 40.0, 40.0, 40.0, 40.0],
    "w_ds": [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 0.05],
    "damping": 0.01,          # lambda of the damped pseudo-inverse [units of sqrt(w) * m/rad]
    "kp_posture": 25.0,       # null-space posture PD [1/s^2]
    "kd_posture": 10.0,       # [1/s]
    "feedforward": True,      # a_ff from the reference stream (else a_ff = 0)
}
KEYS = tuple(DEFAULTS)
LIST_LENGTHS = {"kp_ss": 9, "kd_ss": 9, "w_ss": 9, "kp_ds": 7, "kd_ds": 7, "w_ds": 7}


def combined_gains(kp, kd, w, labels) -> tuple:
    """Per-output gains for the feasible gait's labels from the thesis-gait ones: the HAT's (O1's)
    for com, O1 and hat rows, the heel's for the swing heel and foot rows (DS: the pivot heel's)."""
    heel = 3 if len(kp) == 9 else 6
    pick = np.array([heel if lab.startswith(("heel", "foot")) else 0 for lab in labels])
    return kp[pick], kd[pick], w[pick]


def damped_solve(A: np.ndarray, b: np.ndarray, lam: float, z_post: np.ndarray) -> np.ndarray:
    """z = A^+_lambda b + (I - A^+_lambda A) z_post via one SVD of A."""
    U, sv, Vt = np.linalg.svd(A, full_matrices=True)
    n = A.shape[1]
    s_full = np.zeros(n)
    s_full[:len(sv)] = sv
    gain = s_full / (s_full ** 2 + lam ** 2)
    leak = lam ** 2 / (s_full ** 2 + lam ** 2)          # damped null-space weights
    Ub = np.zeros(n)
    k = min(A.shape[0], n)
    Ub[:k] = U[:, :k].T @ b
    return Vt.T @ (gain * Ub) + Vt.T @ (leak * (Vt @ z_post))


def _section(cfg_section: dict | None) -> dict:
    cfg = dict(DEFAULTS)
    unknown = sorted(set(cfg_section or {}) - set(DEFAULTS))
    if unknown:
        raise ValueError(f"{SECTION}: unknown key(s) {', '.join(unknown)}; "
                         f"expected some of {', '.join(KEYS)}")
    cfg.update(cfg_section or {})
    for key, n in LIST_LENGTHS.items():
        if len(cfg[key]) != n:
            raise ValueError(f"{SECTION}.{key}: expected {n} numbers, got {len(cfg[key])}")
    return cfg


class ResolvedAccelerationController(ControlLaw):
    """Command accelerations u (12,) by task-space PD and a damped pseudo-inverse.

    A law of control/api.py on the context's terms (its outputs, loop closure and chain); its
    parameters are the core config's `resolved_acceleration:` section (missing keys take DEFAULTS);
    the context's dt (simulation.dt) differentiates the reference stream for a_ff.
    `ResolvedAccelerationController(model, cfg_section, rtol, tick_period)` builds one outside the loop.
    """

    name = "resolved_acceleration"
    config_section = SECTION
    command_interface = ACCELERATION

    def __init__(self, model: WalkerModel | None = None, cfg_section: dict | None = None, rtol: float = 1e-9,
                 tick_period: float | None = None):
        if model is not None:
            if tick_period is None:
                raise ValueError("tick_period: the loop's tick simulation.dt is required")
            from .context import ControlContext
            self.configure(ControlContext(model, tick_period, rtol, cfg_section, law=self.name))

    def configure(self, context) -> None:
        self.context = context
        self.model = context.model
        self.rtol = float(context.rank_tolerance)
        c = _section(context.parameters)
        self.gains = {
            "ss": tuple(np.asarray(c[k], float) for k in ("kp_ss", "kd_ss", "w_ss")),
            "ds": tuple(np.asarray(c[k], float) for k in ("kp_ds", "kd_ds", "w_ds")),
        }
        self.damping = float(c["damping"])
        self.kp_posture = float(c["kp_posture"])
        self.kd_posture = float(c["kd_posture"])
        self.feedforward = bool(c["feedforward"])
        self.tick_period = float(context.dt)
        if self.tick_period <= 0.0:
            raise ValueError(f"tick_period must be > 0, got {context.dt!r}")
        self.reset()

    def reset(self, phase=None):
        """Forget the reference history and the phase-start posture."""
        self._prev = None            # (phase, dt, v_des) of the previous tick
        self._posture = None         # (phase, q at the phase's first tick)

    def feedforward_acceleration(self, phase: int, ref: Reference) -> np.ndarray:
        """a_ff: backward difference of the reference velocity (0 on a phase's first tick)."""
        v = np.asarray(ref.v_des, float)
        prev = self._prev
        self._prev = (phase, float(ref.dt), v.copy())
        if (not self.feedforward or prev is None or prev[0] != phase
                or prev[1] != float(ref.dt) or prev[2].shape != v.shape):
            return np.zeros_like(v)
        return (v - prev[2]) / self.tick_period

    def command(self, phase, q, qd, ref: Reference, points) -> np.ndarray:
        """u outside the loop (no tick): the context brought to this state, then update."""
        ph = phase_id(phase)
        self.context.at(self.context.tick + 1, ph, ControlState(np.asarray(q, float), np.asarray(qd, float),
                                                                 np.asarray(points, float)))
        return self.update(self.context.tick, 0.0, self.context.dt, ph, self.context.state, ref)

    def update(self, tick, t, dt, phase, state, reference) -> np.ndarray:
        ctx = self.context
        ref = reference
        ph = phase_id(phase)
        ds = is_double_support(ph)
        chain = ctx.chain
        q = state.q
        qd = state.qd
        idx = chain.active
        kp, kd, w = self.gains["ds" if ds else "ss"]
        if ref.labels[0] == "com.x":                 # the feasible gait's outputs
            kp, kd, w = combined_gains(kp, kd, w, ref.labels)
        pos, vel, J, bias = ctx.outputs(ref)
        J = J[:, idx]

        # reference moved from t + dt back to t (module docstring)
        dt = float(ref.dt)
        a_ff = self.feedforward_acceleration(ph, ref)
        v_star = np.asarray(ref.v_des, float)
        v_ref = v_star - a_ff * dt
        p_ref = np.asarray(ref.p_des, float) - v_star * dt + 0.5 * a_ff * dt * dt
        a_des = a_ff + kp * (p_ref - pos) + kd * (v_ref - vel)

        # null-space posture: hold the phase's starting joint angles, damp the rest
        if self._posture is None or self._posture[0] != ph:
            self._posture = (ph, q.copy())
        qdd_post = (self.kp_posture * (self._posture[1][idx] - q[idx])
                    - self.kd_posture * qd[idx])

        n = chain.n
        if ds:
            Phi, gamma = ctx.loop_closure()
            Phi, rhs = Phi[:, idx], -gamma
            U, sv, Vt = np.linalg.svd(Phi)
            rank = int((sv > self.rtol * sv[0]).sum())
            qdd_p = Vt[:rank].T @ ((U[:, :rank].T @ rhs) / sv[:rank])
            N = Vt[rank:].T
        else:
            qdd_p = np.zeros(n)
            N = np.eye(n)
        sw = np.sqrt(w)
        A = sw[:, None] * (J @ N)
        b = sw * (a_des - bias - J @ qdd_p)
        z = damped_solve(A, b, self.damping, N.T @ qdd_post)
        qdd = qdd_p + N @ z
        u = np.zeros(12)
        u[idx] = qdd
        return u
