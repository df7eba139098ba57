"""The pinocchio section: the plant's direct dynamics with every reaction against Pinocchio doing
the same work on the same states (SS: ABA, then RNEA for the joint wrenches; DS: constraintDynamics
with a 6-D toe weld, or the KKT of test/pinocchio_reference.py, then RNEA with the toe wrench)."""
from __future__ import annotations

import math
import time

import numpy as np

from humanoid_gait.dynamics import kernels
from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.dynamics.plant import step_output_size, step_outputs, step_sizes
from humanoid_gait.dynamics.solve import direct_dynamics, stage_kernel_args
from humanoid_gait.model.phases import PHASES
from humanoid_gait.model.tree import WalkerModel
from humanoid_gait.sim import build_model

from .common import stats, support_kind, tick_period


def compiled_direct_dynamics(model: WalkerModel, phase, q, qd, torques, dt: float, rtol: float = 1e-9):
    """The plant's own direct dynamics (kernels.plant_step with no integration substep): (ok, qdd over
    the chain, [qdd; every reaction], rcond, joint moments, ground rows)."""
    chain = model.chain(phase)
    geo, ne, moments_args, ground_args, _, origin = stage_kernel_args(model, chain)
    act = chain.active
    q = np.asarray(q, dtype=float)
    qd = np.asarray(qd, dtype=float)
    n, n_x, n_joints = step_sizes(model, chain)
    out = np.empty(step_output_size(n, n_x, n_joints))
    full = np.zeros(12)                  # the 12-vector and fixed-layout outputs are not read here
    ok, rcond, *_ = kernels.plant_step(geo, ne, moments_args, ground_args, q[act], qd[act], origin, origin,
                                       origin, model.params.gravity, np.asarray(torques, dtype=float),
                                       dt, 0, False, 1e-12, rtol, 20, act, np.zeros(0, dtype=np.int64), out,
                                       full, full, full, full)
    x, moments, ground, _ = step_outputs(out, n, n_x, n_joints)
    return ok, x[:n], x, rcond, moments, ground


class PinocchioPhase:
    """Pinocchio doing the plant's work for one phase: accelerations and every joint wrench.

    SS: `aba`, then `rnea` (the joint wrenches, in data.f). DS, two ways: Pinocchio's own
    `constraintDynamics` with a 6-D weld of the toe joint (LOCAL frame), then `rnea` with the toe
    wrench as external force (the joint wrenches); and the KKT of test/pinocchio_reference.py
    (crba + rnea + toe Jacobian, assembled and solved in numpy), then the same `rnea`. Each returns
    (a, tau from the wrench pass), the latter equal to the applied torques."""

    def __init__(self, params, phase_name: str):
        import pinocchio as pin          # optional: the section is skipped without it
        from humanoid_gait.pinocchio_chain import build_chain
        self.pin = pin
        self.model, self.thetas, self.toe_frame = build_chain(params, phase_name)
        self.data = self.model.createData()
        self.nv = self.model.nv
        if self.toe_frame is not None:
            frame = self.model.frames[self.toe_frame]
            self.toe_joint = frame.parentJoint if hasattr(frame, "parentJoint") else frame.parent
            self.fext = pin.StdVec_Force()
            for _ in range(self.model.njoints):
                self.fext.append(pin.Force.Zero())
            self.kkt_matrix = np.zeros((self.nv + 6, self.nv + 6))
            weld = pin.RigidConstraintModel(pin.ContactType.CONTACT_6D, self.model, self.toe_joint,
                                            pin.SE3.Identity(), pin.ReferenceFrame.LOCAL)
            self.welds = pin.StdVec_RigidConstraintModel()
            self.welds.append(weld)
            self.weld_data = pin.StdVec_RigidConstraintData()
            self.weld_data.append(weld.createData())
            self.cd_data = self.model.createData()
            pin.initConstraintDynamics(self.model, self.cd_data, self.welds, self.weld_data)
            self.prox = pin.ProximalSettings(1e-12, 0.0, 1)      # mu = 0: the exact KKT, one pass

    def solve(self, q, v, tau):
        """SS: aba + rnea; DS: constraintDynamics + rnea."""
        pin, m = self.pin, self.model
        if self.toe_frame is None:
            d = self.data
            a = pin.aba(m, d, q, v, tau)
            return a, pin.rnea(m, d, q, v, a)             # joint wrenches in d.f
        d = self.cd_data
        a = pin.constraintDynamics(m, d, q, v, tau, self.welds, self.weld_data, self.prox)
        lam = d.lambda_c                                  # toe wrench, LOCAL frame of the toe joint
        self.fext[self.toe_joint] = pin.Force(lam[:3], lam[3:])
        return a, pin.rnea(m, d, q, v, a, self.fext)      # joint wrenches in d.f

    def solve_kkt(self, q, v, tau):
        """DS as test/pinocchio_reference.py: the KKT system assembled and solved in numpy."""
        pin, m, d = self.pin, self.model, self.data
        nv = self.nv
        M = pin.crba(m, d, q)
        M = np.triu(M) + np.triu(M, 1).T
        b = pin.rnea(m, d, q, v, np.zeros(nv))
        pin.computeJointJacobians(m, d, q)
        pin.forwardKinematics(m, d, q, v, np.zeros(nv))
        pin.updateFramePlacements(m, d)
        J = pin.getFrameJacobian(m, d, self.toe_frame, pin.LOCAL_WORLD_ALIGNED)
        gamma = pin.getFrameClassicalAcceleration(m, d, self.toe_frame, pin.LOCAL_WORLD_ALIGNED).vector
        K = self.kkt_matrix
        K[:nv, :nv] = M
        K[:nv, nv:] = -J.T
        K[nv:, :nv] = J
        K[nv:, nv:] = 0.0
        sol = np.linalg.solve(K, np.concatenate([tau - b, -gamma]))
        a, lam = sol[:nv], sol[nv:]
        R = d.oMi[self.toe_joint].rotation
        self.fext[self.toe_joint] = pin.Force(R.T @ lam[:3], R.T @ lam[3:])
        return a, pin.rnea(m, d, q, v, a, self.fext)


def _time_pass(states, fn, repeats: int) -> list[float]:
    """Per-state wall time of fn(state), the best of `repeats` passes over all states (each pass
    in order, so each function runs warm, as it would in its own loop)."""
    clock = time.perf_counter
    best = [math.inf] * len(states)
    for _ in range(repeats):
        for i, st in enumerate(states):
            t0 = clock()
            fn(st)
            best[i] = min(best[i], clock() - t0)
    return best


def run_pinocchio(cfg: dict, states: list, repeats: int = 2) -> dict:
    """The plant's direct dynamics and Pinocchio's on the same states, median per phase type."""
    try:
        import pinocchio                 # optional: the section is skipped without it
    except ImportError as exc:
        return {"status": "skipped", "message": f"pinocchio is not installed ({exc})"}
    model = build_model(cfg)
    params = model.params
    rtol = float(cfg["simulation"]["rank_tolerance"])
    dt = tick_period(cfg)
    gravity = params.gravity
    pins = {}
    for ph, name in enumerate(PHASES):
        pp = PinocchioPhase(params, name)
        chain = model.chain(name)
        if tuple(pp.thetas) != tuple(chain.thetas):
            return {"status": "skipped",
                    "message": f"{name}: Pinocchio chain order {pp.thetas} differs from the core's {chain.thetas}"}
        pins[ph] = (pp, chain, np.asarray(chain.active))

    def ours(st):
        phase, q, qd, _root, T = st
        return compiled_direct_dynamics(model, phase, q, qd, T, dt, rtol)

    def ours_general(st):
        phase, q, qd, root, T = st
        chain = pins[phase][1]
        return direct_dynamics(model, ChainKinematics(model, chain, q, qd, root), T, gravity, rtol)[0]

    def theirs(st, kkt=False):
        phase, q, qd, _root, T = st
        pp, _chain, idx = pins[phase]
        return (pp.solve_kkt if kkt else pp.solve)(q[idx], qd[idx], T[idx])

    out = {"status": "ok", "states": len(states), "pinocchio": pinocchio.__version__, "repeats": repeats}
    for kind in ("SS", "DS"):
        sel = [st for st in states if support_kind(st[0]) == kind]
        if not sel:
            out[kind] = {"ours_s": stats([]), "pinocchio_s": stats([]), "ratio_median": None}
            continue
        t_ours = _time_pass(sel, ours, repeats)
        t_pin = _time_pass(sel, theirs, repeats)
        t_general = _time_pass(sel, ours_general, repeats)
        entry = {"ours_s": stats(t_ours), "pinocchio_s": stats(t_pin), "ours_general_s": stats(t_general),
                 "pinocchio_method": "aba + rnea" if kind == "SS" else "constraintDynamics (6-D toe weld) + rnea"}
        entry["ratio_median"] = entry["ours_s"]["median"] / entry["pinocchio_s"]["median"]
        if kind == "DS":
            t_kkt = _time_pass(sel, lambda st: theirs(st, kkt=True), repeats)
            entry["pinocchio_kkt_s"] = stats(t_kkt)
            entry["ratio_median_kkt"] = entry["ours_s"]["median"] / entry["pinocchio_kkt_s"]["median"]
        # agreement on the same states (not timed)
        err_qdd = err_tau = err_kkt = 0.0
        for st in sel:
            phase, q, qd, root, T = st
            idx = pins[phase][2]
            ok, qdd_ours, *_ = ours(st)
            if not ok:                          # handed to the reference path (rank deficient)
                qdd_ours = ours_general(st).qdd[idx]
            a, tau = theirs(st)
            scale = max(float(np.max(np.abs(a))), 1.0)
            err_qdd = max(err_qdd, float(np.max(np.abs(qdd_ours - a))) / scale)
            err_tau = max(err_tau, float(np.max(np.abs(tau - T[idx]))) / max(float(np.max(np.abs(T[idx]))), 1.0))
            if kind == "DS":
                a_kkt, _ = theirs(st, kkt=True)
                err_kkt = max(err_kkt, float(np.max(np.abs(qdd_ours - a_kkt))) / scale)
        entry["max_rel_diff_qdd"] = err_qdd
        entry["max_rel_residual_tau"] = err_tau
        if kind == "DS":
            entry["max_rel_diff_qdd_kkt"] = err_kkt
        out[kind] = entry
    out["note"] = ("ours = the plant's compiled direct dynamics (kernels.plant_step without the integration: "
                   "kinematics, q̈, every joint force and reaction moment, joint moments, ground wrenches and CoP) "
                   "in one call; ours_general = ChainKinematics + solve.direct_dynamics (the reference path); "
                   "Pinocchio SS = aba + rnea, DS = constraintDynamics + rnea with the toe wrench (also the numpy "
                   "KKT of test/pinocchio_reference.py); both called from Python, "
                   f"each in its own pass over the same states, best of {repeats} per state")
    return out
