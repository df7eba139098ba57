"""Computed-torque stage (section 3.3): joint torques realising the command accelerations.

SS: T = A^-1 (M u + B) (3.118), computed directly from the Newton-Euler system with the
reactions as co-unknowns. DS: the weighted minimum-norm torques of 3.123-3.135 with
W = diag(w_k (1 + power_weight * qd_k^2)) (the thesis's optional power weighting).
See dynamics/solve.py for the reaction elimination. `distribution: contact_qp` chooses instead,
among the same family of torques, those whose ground wrenches lie in both feet's contact
wrench cones with the load ramped from the trailing to the leading foot
(control/contact_distribution.py, docs/contact.md); `min_norm` is the thesis's.
"""
from __future__ import annotations

import numpy as np

from ..dynamics import kernels
from ..dynamics.kinematics import chain_kinematics
from ..dynamics.solve import inverse_dynamics, stage_kernel_args
from ..model.phases import phase_id
from ..model.tree import WalkerModel
from .contact_distribution import DISTRIBUTIONS, ContactDistribution


class ComputedTorque:
    name = "computed_torque"

    def __init__(self, model: WalkerModel, ct: dict, rtol: float = 1e-9, contact: dict | None = None,
                 dt: float = 0.01, heel_o1_distance: float = 0.02, heel_contact_height: float = 0.001):
        self.model = model
        self.heel_contact_height = float(heel_contact_height)   # the pivot's heel is down below this [m]
        self.weights = np.asarray(ct["weights"], dtype=float)
        self.power_weight = float(ct.get("power_weight", 0.0))
        self.rtol = rtol
        self._weights_positive = bool((self.weights > 0).all())
        if self.weights.shape != (12,):
            raise ValueError(f"computed_torque.weights must have 12 entries, got {self.weights.shape}")
        mode = str(ct.get("distribution", "min_norm"))
        if mode not in DISTRIBUTIONS:
            raise ValueError(f"computed_torque.distribution: expected one of {DISTRIBUTIONS}, got {mode!r}")
        self._by_phase: dict = {}                 # phase id -> _phase_args
        self.distribution = None                  # min_norm: the thesis's, unchanged
        if mode == "contact_qp":
            if contact is None:
                raise ValueError("computed_torque.distribution: contact_qp needs the contact section")
            self.distribution = ContactDistribution(model, ct["contact_qp"], contact, dt, heel_o1_distance)

    def weighting(self, qd) -> np.ndarray:
        if self.power_weight == 0.0:       # w (1 + 0 qd^2) = w exactly for the finite qd the plant holds
            return self.weights.copy()
        return self.weights * (1.0 + self.power_weight * np.asarray(qd, float) ** 2)

    def _phase_args(self, ph: int) -> tuple:
        """(chain, its kernel arguments (solve.stage_kernel_args), its Newton-Euler row count) of a
        phase, looked up once."""
        args = self._by_phase.get(ph)
        if args is None:
            chain = self.model.chain(ph)
            args = self._by_phase[ph] = (chain, stage_kernel_args(self.model, chain), 6 * len(chain.moving_bodies))
        return args

    def compute(self, phase, q, qd, u) -> np.ndarray:
        chain, (geo, ne, _, ground_args, sides, origin), rows = self._phase_args(phase_id(phase))
        q = np.asarray(q, dtype=float)
        qd = np.asarray(qd, dtype=float)
        w = self.weights if self.power_weight == 0.0 else self.weighting(qd)   # only read here
        if chain.closed and not (self._weights_positive if self.power_weight == 0.0 else (w > 0).all()):
            raise ValueError("computed-torque weights must be > 0")
        # dynamics are translation invariant: evaluated with the welded heel at the origin
        act = chain.active
        q_a, qd_a, u_a, w_a = q[act], qd[act], np.asarray(u, dtype=float)[act], w[act]
        if chain.closed and self.distribution is not None:
            # the pivoting foot's support (sole or toe pad) by the plant's rule at this state
            T_a = self.distribution.torques(chain, q_a, qd_a, u_a, w_a, self.rtol,
                                            heel_contact_height=self.heel_contact_height)
            if T_a is not None:
                T = np.zeros(12)
                T[act] = T_a
                return T
        T = np.zeros(12)
        stance = self.distribution is not None and not chain.closed   # the contact QP wants its load
        ok, ankle_fz = kernels.computed_torque(geo, ne, q_a, qd_a, origin, self.model.params.gravity, rows, act,
                                               u_a, w_a, self.rtol, T, 3 * ground_args[0] + 2 if stance else -1)
        if ok:
            if stance:
                self.distribution.single_support(sides[0], ground_args[3] - ankle_fz)
            return T
        # rank-deficient double support (zero roll): the general path decides by SVD
        kin = chain_kinematics(self.model, chain, q, qd, origin)
        T, _, _ = inverse_dynamics(self.model, kin, u, self.model.params.gravity, w, self.rtol)
        return T
