"""Plant simulator: holds the joint state of the current phase model and integrates it.

Fixed step `simulation.dt`: explicit Euler (Simulink ode1, the thesis's solver) by default, or
classical RK4; `substeps` internal steps per tick; the torques are held over the tick. In
double support the state is projected back onto the closed loop after every (sub)step, so the
loop-closure error never accumulates; its size after the projection is reported.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from ..errors import ContactViolation, NumericalFailure, StartPostureError
from ..model.names import joint_index
from ..model.phases import PHASES, SIDES, Phase, phase_id
from ..model.tree import WalkerModel
from . import kernels
from .contact import FIELDS, ContactModel, contact_rows, describe_violation, violation_name
from .impact import kinetic_energy, plastic_impact
from .kinematics import ChainKinematics, chain_kinematics
from .loop import project
from .newton_euler import chain_layout
from .reinit import hat_roll, reinitialise
from .solve import (DynamicsResult, GroundWrench, JointWrench, direct_dynamics, dynamics_origin,
                    stage_kernel_args)

# A fixed layout of every joint reaction of every phase (zeros where a phase has none).
REACTION_JOINTS = ("left_hip", "right_hip", "left_knee", "right_knee",
                   "left_ankle", "right_ankle", "left_toe", "right_toe")


CONTACT_CHECKS = ("off", "report", "fail")


class PlantError(NumericalFailure):
    """The plant cannot go on (non-finite input, singular model, diverging state, ...)."""


class PhaseTransitionError(PlantError):
    pass


def reaction_layout(model: WalkerModel) -> tuple:
    labels = []
    for name in REACTION_JOINTS:
        jt = model.physical_joints[name]
        labels += [f"{name}.F{a}" for a in "xyz"]
        labels += [f"{name}.M{'xyz'[int(np.argmax(ax))]}{b}" for b, ax in jt.constraint_axes]
    return tuple(labels)


@dataclass
class StepOutput:
    """What the plant computed for tick k (at the state of tick k, before integrating)."""

    t: float
    tick: int
    phase: int
    qdd: np.ndarray
    torques: np.ndarray
    reactions: np.ndarray                 # fixed layout, see `reaction_layout`
    ground: dict = field(default_factory=dict)   # side -> GroundWrench
    loop_error: float = 0.0               # toe position error after the step [m]
    loop_orientation_error: float = 0.0   # [rad]
    rank: int = 0
    conditioning: float = 1.0
    joint_wrench_source: object = None    # () -> (names, forces, moments, points), see `joints`
    contact_rows: np.ndarray | None = None   # (2, len(contact.FIELDS)): the recorded contact rows
    contact_source: object = None         # () -> side -> contact.ContactState, see `contacts`

    @cached_property
    def contacts(self) -> dict:
        """side -> contact.ContactState of every foot in contact (dynamics/contact.py's definition of
        the rows in contact_rows), built on first use."""
        return {} if self.contact_source is None else self.contact_source()

    @cached_property
    def joint_wrench_arrays(self) -> tuple | None:
        """(names, forces (J, 3), moments (J, 3), points (J, 3)) of every joint, built on first use."""
        return None if self.joint_wrench_source is None else self.joint_wrench_source()

    @cached_property
    def joints(self) -> dict:
        """Joint name -> JointWrench (proximal on distal, earth frame), built on first use."""
        if self.joint_wrench_arrays is None:
            return {}
        names, forces, moments, points = self.joint_wrench_arrays
        return {name: JointWrench(forces[i].copy(), moments[i], points[i]) for i, name in enumerate(names)}


def joint_wrench_arrays(system, model: WalkerModel, reactions, moments, shift) -> tuple:
    """(names, forces (J, 3), moments (J, 3), points (J, 3)) of every joint of the chain, the
    joint points moved by `shift`."""
    lay = chain_layout(model, system.chain)
    names = lay.joint_names
    return names, reactions[:3 * len(names)].reshape(-1, 3), moments, system.kin.P[lay.joint_point_index] + shift


def step_sizes(model: WalkerModel, chain) -> tuple[int, int, int]:
    """(n joints, n_x unknowns [qdd; reactions], n_joints joints with moments) of a chain: the
    sizes in kernels.plant_step's packed output."""
    return chain.n, chain.n + len(chain_layout(model, chain).labels), int(stage_kernel_args(model, chain)[2][0])


def step_output_size(n: int, n_x: int, n_joints: int) -> int:
    """Length of kernels.plant_step's packed output (sizes as step_sizes)."""
    return n_x + 3 * n_joints + 18 + 3 * (n + 1)


def _joint_wrench_arrays(tc: "_TickConstants", out: np.ndarray, root: np.ndarray) -> tuple:
    """StepOutput.joint_wrench_arrays of a compiled tick from its packed output (the joint points
    moved from the dynamics' origin to the plant's root)."""
    x, moments, _, P = step_outputs(out, tc.n, tc.n_x, tc.n_joints)
    return (tc.joint_names, x[tc.n:tc.n + tc.n_joint_forces].reshape(-1, 3), moments,
            P[tc.joint_point_index] + (root - tc.origin))


def step_outputs(out: np.ndarray, n: int, n_x: int, n_joints: int) -> tuple:
    """kernels.plant_step's packed output as ([qdd; reactions] (n_x,), joint moments (n_joints, 3),
    ground rows (2, 9), joint positions P (n + 1, 3)): views."""
    b = n_x + 3 * n_joints
    return out[:n_x], out[n_x:b].reshape(n_joints, 3), out[b:b + 18].reshape(2, 9), out[b + 18:].reshape(n + 1, 3)


class _TickConstants:
    """What the compiled tick needs of a phase that never changes (looked up once per phase)."""

    def __init__(self, model: WalkerModel, phase: int):
        self.phase = Phase.of(phase)
        self.chain = chain = model.chain(phase)
        self.act = chain.active
        self.n = chain.n
        (self.geo, self.ne, self.moments_args, self.ground_args, self.sides,
         self.origin) = stage_kernel_args(model, chain)
        lay = chain_layout(model, chain)
        self.labels = lay.labels
        self.joint_names = lay.joint_names
        self.n_joint_forces = 3 * len(lay.joint_names)
        self.joint_point_index = lay.joint_point_index
        _, self.n_x, self.n_joints = step_sizes(model, chain)
        self.out_size = step_output_size(self.n, self.n_x, self.n_joints)
        self.ground_at = self.n_x + 3 * self.n_joints      # where step_outputs' ground rows start
        self._slots = None

    def reaction_slots(self, plant: "Plant") -> np.ndarray:
        if self._slots is None:
            self._slots = np.array([plant._reaction_index[lab] for lab in self.labels], dtype=np.int64)
        return self._slots


class Plant:
    name = "plant"

    def __init__(self, model: WalkerModel, simulation: dict, gait: dict | None = None,
                 contact: dict | None = None, heel_contact_height: float = 1e-3):
        self.model = model
        self.dt = float(simulation["dt"])
        self.integrator = str(simulation["integrator"]).lower()
        if self.integrator not in ("euler", "rk4"):
            raise ValueError(f"simulation.integrator: expected 'euler' or 'rk4', got {self.integrator!r}")
        self.substeps = int(simulation["substeps"])
        self.loop_tol = float(simulation["loop_tolerance"])
        self.rtol = float(simulation["rank_tolerance"])
        self.max_joint_speed = float(simulation.get("max_joint_speed", 100.0))
        self.loop_failure = float(simulation.get("loop_failure", 1e-6))
        self.gait = gait
        self.contact_check = str(contact["check"]) if contact is not None else "off"
        if self.contact_check not in CONTACT_CHECKS:
            raise ValueError(f"contact.check: expected one of {CONTACT_CHECKS}, got {self.contact_check!r}")
        self.contact = (ContactModel(model.params, contact, heel_contact_height)
                        if self.contact_check != "off" else None)
        self.reaction_labels = reaction_layout(model)
        self._reaction_index = {lab: i for i, lab in enumerate(self.reaction_labels)}
        self._reaction_slots: dict = {}          # a phase's labels -> positions in the layout
        self._held_kinematics = None             # (phase, q, qd, root_origin, ChainKinematics, key points, velocities)
        self._tick_cache: dict = {}              # phase -> _TickConstants
        self.compiled = True                     # False: every tick through _reference_step
        self.t = 0.0
        self.tick = 0
        self.phase = 0
        self.q = np.zeros(12)
        self.qd = np.zeros(12)
        self.root_origin = np.zeros(3)
        self.toe_anchor = np.zeros(3)
        self.loop_error = 0.0
        if gait is not None:
            self.reset()

    # -- state ------------------------------------------------------------------------
    def reset(self):
        """The starting posture (gait.start_phase, double support, at rest)."""
        g = self.gait
        ph = phase_id(g["start_phase"])
        if not Phase.of(ph).double_support:
            raise ValueError("gait.start_phase must be a double-support phase (LDS or RDS)")
        w = float(g["stance_half_width"])
        front = float(g["start_o1_behind_heel"])
        stride = float(g["start_stride"])
        y_flat = w if Phase.of(ph).flat_side == "left" else -w
        o1 = np.array([0.0, 0.0, float(g["o1_height"])])
        flat_heel = np.array([front, y_flat, 0.0])
        pivot_heel = np.array([front - stride, -y_flat, 0.0])
        v_o1 = np.array([float(g["start_speed"]), 0.0, 0.0])
        try:
            q, qd, root, toe, err = reinitialise(self.model, ph, o1, 0.0, flat_heel, pivot_heel,
                                                 v_o1, np.zeros(3), self.rtol, self.loop_tol)
        except ValueError as exc:
            raise StartPostureError(
                f"starting posture ({PHASES[ph]}, O1 at {o1[2]:.3f} m, heels {front:.3f} and "
                f"{front - stride:.3f} m, half width {w:.3f} m) is unreachable: {exc}") from exc
        self.set_state(0.0, 0, ph, q, qd, root, toe)
        self.loop_error = err

    def set_state(self, t, tick, phase, q, qd, root_origin, toe_anchor=None):
        self.t, self.tick, self.phase = float(t), int(tick), phase_id(phase)
        self.q = np.array(q, dtype=float)
        self.qd = np.array(qd, dtype=float)
        self.root_origin = np.array(root_origin, dtype=float)
        self.toe_anchor = np.zeros(3) if toe_anchor is None else np.array(toe_anchor, float)

    def state(self) -> dict:
        return {"t": self.t, "tick": self.tick, "phase": self.phase, "q": self.q.copy(),
                "qd": self.qd.copy(), "root_origin": self.root_origin.copy(),
                "toe_anchor": self.toe_anchor.copy()}

    def kinematics(self, with_velocity=True) -> ChainKinematics:
        """Kinematics of the current state (with velocities either way: one build serves the
        key points, their velocities and the phase switch), kept until the state arrays or the
        phase are replaced (the plant never edits them in place without a phase change). Built
        with the key points and their velocities in the same kernel call (a tick asks for them
        before and after the phase selection)."""
        held = self._held_kinematics
        if (held is not None and held[0] == self.phase and held[1] is self.q and held[2] is self.qd
                and held[3] is self.root_origin):
            return held[4]
        chain = self.model.chain(self.phase)
        kin, pts, vel = ChainKinematics.with_points(self.model, chain, self.q, self.qd, self.root_origin,
                                                    *_key_point_spec(self.model, chain))
        self._held_kinematics = (self.phase, self.q, self.qd, self.root_origin, kin, pts, vel)
        return kin

    def key_points(self) -> np.ndarray:
        """(6, 3) key points of the current state (see `key_points`; kept with the kinematics)."""
        self.kinematics()
        return self._held_kinematics[5]

    def key_point_velocities(self) -> np.ndarray:
        self.kinematics()
        return self._held_kinematics[6]

    def kinetic_energy(self) -> float:
        """The walker's kinetic energy [J] in the current state."""
        kin = self.kinematics()
        return kinetic_energy(self.model, kin, self.qd[kin.chain.active])

    # -- phase switching ------------------------------------------------------------------
    def set_phase(self, phase) -> bool:
        """Switch the phase model. Entering double support re-initialises by inverse
        kinematics; leaving it keeps the joint state. Returns True if the phase changed."""
        new = phase_id(phase)
        old = self.phase
        if new == old:
            return False
        kin = self.kinematics()
        to, was = Phase.of(new), Phase.of(old)
        if to.double_support:
            heel_local = (0.0, 0.0, -self.model.params.a_ankle)
            flat, pivot = kin.point(to.flat_foot, heel_local), kin.point(to.swing_foot, heel_local)
            flat_heel = np.array([flat[0], flat[1], 0.0])          # both feet put flat on the ground
            pivot_heel = np.array([pivot[0], pivot[1], 0.0])
            o1 = kin.origin(1)
            v_o1 = kin.point_velocity(1, o1)
            omega1 = kin.angular_velocity(1)
            rates = None
            if self.gait is not None and self.gait.get("heel_strike") == "impact":
                # the feasible gait: heel strike as a plastic impact, which only dissipates
                qd_plus, energy = plastic_impact(self.model, kin, self.qd[kin.chain.active], self.rtol)
                rates = (np.zeros(12), energy)
                rates[0][kin.chain.active] = qd_plus
            try:
                q, qd, root, toe, err = reinitialise(
                    self.model, new, o1, hat_roll(kin.rotation(1)), flat_heel, pivot_heel,
                    v_o1, omega1, self.rtol, self.loop_tol, rates)
            except (ValueError, np.linalg.LinAlgError) as exc:
                raise PhaseTransitionError(f"entering {PHASES[new]} failed: {exc}",
                                           self.tick, PHASES[old]) from exc
            self.q, self.qd, self.root_origin, self.toe_anchor = q, qd, root, toe
            self.loop_error = err
        elif was.flat_side == to.flat_side and was.double_support:
            k = joint_index(was.swing_toe)
            self.q[k] = 0.0            # the lifted foot is one rigid body in SS (toe unused)
            self.qd[k] = 0.0
            self.loop_error = 0.0
        else:
            raise PhaseTransitionError(
                f"no transition from {PHASES[old]} to {PHASES[new]}: the new stance foot "
                f"({to.flat_side}) is not flat on the ground", self.tick, PHASES[old])
        self.phase = new
        return True

    def check_contacts(self, out: "StepOutput") -> None:
        """With contact.check = fail: raise ContactViolation for the first infeasible foot of `out`
        (called once the tick's results are recorded, so the record is complete up to it)."""
        if self.contact_check != "fail":
            return
        codes = out.contact_rows[:, FIELDS.index("violation")].tolist()
        for side, code in zip(SIDES, codes):
            if code > 0:                  # NaN (off the ground) is not
                c = out.contacts[side]
                raise ContactViolation(out.tick, PHASES[out.phase], side, violation_name(code),
                                       describe_violation(c, self.contact.mu, self.contact.min_normal_force))

    # -- integration ------------------------------------------------------------------
    def _fail(self, reason: str):
        raise PlantError(reason, self.tick, PHASES[self.phase])

    def _dynamics(self, q, qd, torques) -> DynamicsResult:
        # translation invariant: solved with the welded heel at the origin (as the computed
        # torque does), then the centres of pressure are moved to where the foot is
        origin = dynamics_origin(self.model)
        kin = chain_kinematics(self.model, self.model.chain(self.phase), q, qd, origin)
        try:
            res, system = direct_dynamics(self.model, kin, torques, self.model.params.gravity,
                                          self.rtol)
        except np.linalg.LinAlgError as exc:
            self._fail(f"singular Newton-Euler system ({exc})")
        if not np.isfinite(res.qdd).all():
            self._fail("the Newton-Euler solve returned non-finite accelerations")
        shift = self.root_origin - origin
        for w in res.ground.values():
            w.cop = w.cop + shift
        res.system = system
        return res

    def step(self, torques) -> StepOutput:
        T = np.asarray(torques, dtype=float)
        if T.shape != (12,):
            self._fail(f"torques must have 12 entries, got shape {T.shape}")
        if not math.isfinite(sum(T.tolist())):   # a numpy reduction costs more; the exact test when it flags
            bad = [f"theta{i + 2}" for i in np.flatnonzero(~np.isfinite(T))]
            if bad:
                self._fail(f"non-finite torque on {', '.join(bad)}")
        tc = self._tick_constants(self.phase)
        chain = tc.chain
        T = T * chain.active_mask                 # a copy, zero on joints outside the chain
        kin = heel = None
        if self.contact is not None:
            kin = self.kinematics()                           # the state of tick k
            if tc.phase.double_support:   # the pivoting heel is a key point: its height and speed are kept
                i = tc.phase.swing_heel
                heel = (float(self.key_points()[i, 2]), float(self.key_point_velocities()[i, 2]))
        out = self._compiled_step(tc, T, kin, heel) if self.compiled else None
        if out is None:
            out = self._reference_step(chain, T)
        if kin is None:
            out.contact_rows = np.full((2, len(FIELDS)), np.nan)
        else:
            contact, phase, ground = self.contact, tc.phase, out.ground
            out.contact_source = lambda: contact.evaluate(kin, phase, ground, heel)
            if out.contact_rows is None:          # the reference path: from the definition
                out.contact_rows = contact_rows(out.contacts)
        return out

    def _tick_constants(self, phase: int) -> "_TickConstants":
        tc = self._tick_cache.get(phase)
        if tc is None:
            tc = self._tick_cache[phase] = _TickConstants(self.model, phase)
        return tc

    def _compiled_step(self, tc, T, kin=None, heel=None) -> StepOutput | None:
        """The tick in one kernel call (kernels.plant_step), and the contact rows in another when
        `kin` (the state's kinematics; `heel`: the pivoting heel's height and speed) is given; None
        when it hands the tick to the reference path (a rank-deficient double-support system or a
        non-finite result)."""
        act = tc.act
        out = np.empty(tc.out_size)
        q, qd, qdd = self.q.copy(), self.qd.copy(), np.zeros(12)       # the kernel fills the chain's joints
        reactions = np.zeros(len(self.reaction_labels))
        ok, rcond, pos_err, ori_err, fastest, finite = kernels.plant_step(
            tc.geo, tc.ne, tc.moments_args, tc.ground_args, self.q[act], self.qd[act], tc.origin,
            self.root_origin, self.toe_anchor, self.model.params.gravity, T, self.dt, self.substeps,
            self.integrator == "rk4", self.loop_tol, self.rtol, 20, act, tc.reaction_slots(self), out,
            q, qd, qdd, reactions)
        if not ok:
            return None
        self._check_state(tc.chain, q, qd, pos_err, (fastest, finite))
        ground = out[tc.ground_at:tc.ground_at + 18].reshape(2, 9)   # the CoPs where the feet are
        sides = tc.sides
        ground_out = {sides[0]: GroundWrench(ground[0, :3], ground[0, 3:6], ground[0, 6:])}
        if sides[1] is not None:
            ground_out[sides[1]] = GroundWrench(ground[1, :3], ground[1, 3:6], ground[1, 6:])
        root = self.root_origin
        step = StepOutput(self.t, self.tick, self.phase, qdd, T, reactions, ground_out, pos_err, ori_err,
                          tc.n_x, float(rcond), lambda: _joint_wrench_arrays(tc, out, root),
                          None if kin is None else self.contact.rows(kin, tc.phase, ground, heel))
        self._advance(q, qd, pos_err)
        return step

    def _check_state(self, chain, q, qd, pos_err, measured=None) -> None:
        """`measured`: (largest |qd|, all finite) of the chain's joints, when the kernel has them
        (the joints outside the chain keep their checked values)."""
        if measured is None:
            fastest = float(np.abs(qd).max())           # NaN when qd has one
            # q.sum() is finite when every q is (up to overflow, which the exact test then clears)
            finite = (math.isfinite(fastest) and math.isfinite(q.sum())) or bool(
                np.isfinite(q).all() and np.isfinite(qd).all())
        else:
            fastest, finite = measured
        if not finite:
            self._fail("the state became non-finite")
        if fastest > self.max_joint_speed:
            speeds = np.abs(qd)
            fastest = float(speeds.max())
            k = int(np.argmax(speeds))
            self._fail(f"diverging state: theta{k + 2} at {fastest:.1f} rad/s "
                       f"(> simulation.max_joint_speed = {self.max_joint_speed:g})")
        if chain.closed and pos_err > self.loop_failure:
            self._fail(f"the double-support loop cannot be closed: toe {pos_err:.2e} m off "
                       f"(> simulation.loop_failure = {self.loop_failure:g})")

    def _advance(self, q, qd, pos_err) -> None:
        self.q, self.qd = q, qd
        self.tick += 1
        self.t = self.tick * self.dt
        self.loop_error = pos_err

    def _reference_step(self, chain, T) -> StepOutput:
        """The tick through the general functions (direct_dynamics, loop.project): the definition
        the compiled step is tested against, and the path for ticks it hands back."""
        first = self._dynamics(self.q, self.qd, T)
        h = self.dt / self.substeps
        q, qd = self.q.copy(), self.qd.copy()
        pos_err = ori_err = 0.0
        for i in range(self.substeps):
            if self.integrator == "euler":
                qdd = first.qdd if i == 0 else self._dynamics(q, qd, T).qdd
                q, qd = q + h * qd, qd + h * qdd
            else:
                k1 = first.qdd if i == 0 else self._dynamics(q, qd, T).qdd
                v1 = qd
                k2 = self._dynamics(q + 0.5 * h * v1, qd + 0.5 * h * k1, T).qdd
                v2 = qd + 0.5 * h * k1
                k3 = self._dynamics(q + 0.5 * h * v2, qd + 0.5 * h * k2, T).qdd
                v3 = qd + 0.5 * h * k2
                k4 = self._dynamics(q + h * v3, qd + h * k3, T).qdd
                v4 = qd + h * k3
                q = q + h / 6.0 * (v1 + 2 * v2 + 2 * v3 + v4)
                qd = qd + h / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)
            if chain.closed:
                q, qd, pos_err, ori_err = project(self.model, chain, q, qd, self.root_origin,
                                                  self.toe_anchor, self.loop_tol, self.rtol)
        self._check_state(chain, q, qd, pos_err)
        arrays = joint_wrench_arrays(first.system, self.model, first.reactions, first.moments,
                                     self.root_origin - dynamics_origin(self.model))
        out = StepOutput(self.t, self.tick, self.phase, first.qdd, T,
                         self._fixed_reactions(first.reaction_labels, first.reactions), first.ground,
                         pos_err, ori_err, first.rank, first.conditioning,
                         lambda: arrays)
        self._advance(q, qd, pos_err)
        return out

    def _fixed_reactions(self, labels: tuple, reactions: np.ndarray) -> np.ndarray:
        where = self._reaction_slots.get(labels)
        if where is None:
            where = self._reaction_slots[labels] = np.array(
                [self._reaction_index[lab] for lab in labels], dtype=np.int64)
        out = np.zeros(len(self.reaction_labels))
        out[where] = reactions
        return out


KEY_POINT_BODIES = (1, 1, 10, 11, 10, 11)      # O1, G1, A10, A11, O12, O13 (KEY_POINTS order)


def _key_point_spec(model: WalkerModel, chain) -> tuple:
    """(chain body indices (6,), body-frame points (6, 3)) of the key points, per chain."""
    return chain.cache.get("key_point_spec", lambda: _build_key_point_spec(model, chain))


def _build_key_point_spec(model: WalkerModel, chain) -> tuple:
    p = model.params
    heel = (0.0, 0.0, -p.a_ankle)
    toe = (p.d_foot, 0.0, -p.a_ankle)
    local = np.array([(0.0, 0.0, 0.0), model.bodies[1].com, heel, heel, toe, toe], dtype=float)
    return np.array([chain.body_index[b] for b in KEY_POINT_BODIES], dtype=np.int64), local


def key_points(model: WalkerModel, kin: ChainKinematics) -> np.ndarray:
    """(6, 3): O1, G1, A10, A11, O12, O13 in the earth frame."""
    return kin.points(*_key_point_spec(model, kin.chain))


def key_point_velocities(model: WalkerModel, kin: ChainKinematics, points: np.ndarray | None = None) -> np.ndarray:
    """(6, 3) velocities of the key points (same order as `key_points`; `points`: them, if known)."""
    m, local = _key_point_spec(model, kin.chain)
    return kin.point_velocities(m, kin.points(m, local) if points is None else points)
