"""ControlContext: everything a control law may read, for the current phase and state (docs/stage_api.md).

Built on the model's owners: the kinematics of the phase's chain (dynamics/kinematics.py), the loop
closure (control/opc.py loop_acceleration_terms), the mass matrix (dynamics/impact.py) and the
inverse dynamics of the computed-torque stage (dynamics/solve.py). Every per-tick quantity is
computed on first request and kept until the next tick, so a law pays only for what it asks.

Conventions: vectors over the joints are 12-vectors theta2..theta13 (JOINT_NAMES), Jacobians are
(rows, 12) with zero columns on joints outside the phase's chain (`active` lists the others); world
frame x forward, z up, SI units. The chain is rooted at the flat foot, welded to the ground.
"""
from __future__ import annotations

import numpy as np

from ..dynamics.contact import FootGeometry
from ..dynamics.impact import mass_matrix
from ..dynamics.kinematics import ChainKinematics
from ..dynamics.solve import inverse_dynamics
from ..model.names import JOINT_NAMES, KEY_POINTS
from ..model.phases import Phase, phase_id
from ..model.tree import WalkerModel
from .api import ControlState
from .opc import loop_acceleration_terms, root_origin_from_points
from .outputs import combined_point_terms, controlled_point_terms

NAMED_POINTS = KEY_POINTS + ("swing_heel", "flat_heel", "swing_toe")
"""Points `point` and its kin know: the key points and, per phase, the swing (DS: pivoting) foot's heel,
the flat foot's heel and the swing foot's toe joint."""


class ControlContext:
    """What a law is given. Fixed for the run:

    model (the WalkerModel), body (its WalkerParameters: mass, height, gravity, a_ankle, d_foot, ...),
    joint_names, key_point_names, dt (tick period, s), rank_tolerance, gravity (m/s^2), foot
    (FootGeometry: heel_to_toe_joint, toe_length, breadth, m), ankle_height (heel to ankle, m),
    parameters (the law's own values, {key: value}), law (its name).

    For the current tick (set by the loop before each update): tick, phase (id), phase_info (Phase),
    double_support, state (ControlState), active (joint indices of the chain), and the methods below.
    """

    def __init__(self, model: WalkerModel, dt: float, rank_tolerance: float = 1e-9, parameters=None,
                 contact: dict | None = None, torque_weights=None, law: str = ""):
        self.model = model
        self.body = model.params
        self.joint_names = JOINT_NAMES
        self.key_point_names = KEY_POINTS
        self.dt = float(dt)
        self.rank_tolerance = float(rank_tolerance)
        self.gravity = float(model.params.gravity)
        contact = contact or {"toe_length": 0.2, "foot_breadth": 0.055}
        self.foot = FootGeometry.from_config(model.params.d_foot, model.params.height, contact)
        self.ankle_height = float(model.params.a_ankle)
        self.parameters = dict(parameters or {})
        self.law = law
        self._weights = np.ones(12) if torque_weights is None else np.asarray(torque_weights, float)
        self.tick, self.phase, self.state = -1, None, None
        self._cache: dict = {}

    @classmethod
    def from_config(cls, model: WalkerModel, cfg: dict, parameters=None, law: str = "") -> "ControlContext":
        sim = cfg["simulation"]
        return cls(model, sim["dt"], sim.get("rank_tolerance", 1e-9), parameters, cfg.get("contact"),
                   cfg.get("computed_torque", {}).get("weights"), law)

    # --- the loop sets the tick ----------------------------------------------------------------
    def at(self, tick: int, phase, state: ControlState) -> "ControlContext":
        """Bring the context to tick `tick` in `phase` at `state` (forgets the previous tick's terms)."""
        self.tick, self.phase, self.state = int(tick), phase_id(phase), state
        self._cache = {}
        return self

    def _cached(self, key, make):
        if key not in self._cache:
            self._cache[key] = make()
        return self._cache[key]

    @property
    def phase_info(self) -> Phase:
        return Phase.of(self.phase)

    @property
    def double_support(self) -> bool:
        return self.phase_info.double_support

    @property
    def chain(self):
        return self.model.chain(self.phase)

    @property
    def active(self) -> np.ndarray:
        """Indices (into the 12 joints) of the joints of the phase's chain."""
        return self.chain.active

    @property
    def kinematics(self) -> ChainKinematics:
        """The chain's kinematics at the state (rooted at the flat foot's ankle, from the key points)."""
        def make():
            s = self.state
            root = root_origin_from_points(self.model, self.phase, s.points)
            return ChainKinematics(self.model, self.chain, np.asarray(s.q, float), np.asarray(s.qd, float), root)
        return self._cached("kin", make)

    def _pad(self, J: np.ndarray) -> np.ndarray:
        out = np.zeros(J.shape[:-1] + (12,))
        out[..., self.active] = J
        return out

    # --- points ---------------------------------------------------------------------------------
    def _body_point(self, name: str):
        ph, heel = self.phase_info, (0.0, 0.0, -self.ankle_height)
        alias = {"swing_heel": KEY_POINTS[ph.swing_heel], "flat_heel": KEY_POINTS[ph.flat_heel],
                 "swing_toe": KEY_POINTS[ph.swing_toe_point]}
        key = alias.get(name, name)
        where = {"O1": (1, (0.0, 0.0, 0.0)), "G1": (1, tuple(self.model.bodies[1].com)),
                 "A10": (10, heel), "A11": (11, heel), "O12": (12, (0.0, 0.0, 0.0)), "O13": (13, (0.0, 0.0, 0.0))}
        if key not in where:
            raise KeyError(f"unknown point {name!r}; expected one of {', '.join(NAMED_POINTS)}")
        body, local = where[key]
        if body not in self.chain.body_index:           # a toe body outside the chain: its foot carries it
            body = {12: ph.swing_foot if ph.swing_toe == 12 else ph.flat_foot,
                    13: ph.swing_foot if ph.swing_toe == 13 else ph.flat_foot}[body]
            local = (self.model.params.d_foot, 0.0, -self.ankle_height)
        return body, local

    def point(self, name: str) -> np.ndarray:
        """World position (3,) [m] of a named point (NAMED_POINTS)."""
        def make():
            body, local = self._body_point(name)
            return self.kinematics.point(body, local)
        return self._cached(("p", name), make)

    def velocity(self, name: str) -> np.ndarray:
        """Its velocity (3,) [m/s]."""
        return self._cached(("v", name), lambda: self.kinematics.point_velocity(self._body_point(name)[0],
                                                                                self.point(name)))

    def jacobian(self, name: str) -> np.ndarray:
        """J (3, 12): velocity = J qd."""
        return self._cached(("J", name), lambda: self._pad(
            self.kinematics.point_jacobian(self._body_point(name)[0], self.point(name))))

    def bias(self, name: str) -> np.ndarray:
        """J-dot qd (3,): the point's acceleration at qdd = 0 [m/s^2]."""
        return self._cached(("b", name), lambda: self.kinematics.point_bias(self._body_point(name)[0],
                                                                            self.point(name)))

    def outputs(self, reference) -> tuple:
        """(positions (m,), velocities (m,), Jacobian (m, 12), bias J-dot qd (m,)) of the outputs the
        reference controls, in its label order (thesis gait: O1, swing heel, G1 / DS O1, G1, pivot heel
        z; feasible gait: whole-body CoM, O1 height, HAT tilt, swing heel and foot)."""
        def make():
            terms = combined_point_terms if reference.labels[0] == "com.x" else controlled_point_terms
            pos, vel, J, bias = terms(self.model, self.kinematics, self.double_support)
            return pos, vel, self._pad(J), bias
        return self._cached(("out", tuple(reference.labels)), make)

    # --- dynamics -------------------------------------------------------------------------------
    def mass_matrix(self) -> np.ndarray:
        """M (12, 12) of the chain (zero outside it) [kg m^2]."""
        return self._cached("M", lambda: self._pad(self._pad(mass_matrix(self.model, self.kinematics)).T).T)

    def inverse_dynamics(self, qdd) -> np.ndarray:
        """The joint torques (12,) [N m] that realise the accelerations qdd (12,) at the state, as the
        computed-torque stage's minimum-norm solution gives them (double support: qdd should satisfy
        the loop closure)."""
        T, _, _ = inverse_dynamics(self.model, self.kinematics, np.asarray(qdd, float), self.gravity,
                                   self._weights, self.rank_tolerance)
        return T

    def bias_torques(self) -> np.ndarray:
        """Torques (12,) at qdd = 0: gravity, Coriolis and centrifugal terms [N m]."""
        return self._cached("h", lambda: self.inverse_dynamics(np.zeros(12)))

    def gravity_torques(self) -> np.ndarray:
        """Torques (12,) holding the posture at rest (qd = 0, qdd = 0) [N m]."""
        def make():
            s = self.state
            kin = ChainKinematics(self.model, self.chain, np.asarray(s.q, float), np.zeros(12),
                                  root_origin_from_points(self.model, self.phase, s.points))
            T, _, _ = inverse_dynamics(self.model, kin, np.zeros(12), self.gravity, self._weights,
                                       self.rank_tolerance)
            return T
        return self._cached("g", make)

    def loop_closure(self) -> tuple:
        """Double support: (Phi (6, 12), gamma (6,)) of the acceleration-level loop closure
        Phi qdd + gamma = 0 (the pivoting toe welded: its angular and linear acceleration vanish).
        Single support: ValueError (no loop)."""
        if not self.double_support:
            raise ValueError(f"loop_closure: {self.phase_info.name} is single support, there is no loop")

        def make():
            Phi, rhs = loop_acceleration_terms(self.kinematics)
            return self._pad(Phi), -rhs
        return self._cached("loop", make)
