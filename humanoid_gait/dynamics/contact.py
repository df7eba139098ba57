"""Contact of a foot with the ground: the support rectangles and the contact wrench conditions.

The thesis welds the stance foot to the ground and never asks whether the ground could hold it.
Here every foot in contact is checked each tick against a rigid rectangular contact with Coulomb
friction (Caron, Pham & Nakamura, "Stability of surface contacts for humanoid robots: closed-form
formulae of the contact wrench cone for rectangular support areas", ICRA 2015). With the wrench
(f, tau) of the ground on the foot taken at the rectangle's centre, in the rectangle's frame
(x along the foot, z up), half-length X and half-width Y, the wrench can be produced by contact
forces inside friction pyramids of coefficient mu at the corners exactly when

    f_z > 0,   |f_x| <= mu f_z,   |f_y| <= mu f_z                     (friction)
    |tau_x| <= Y f_z,   |tau_y| <= X f_z                               (CoP inside the rectangle)
    tau_min <= tau_z <= tau_max                                        (yaw torque)
    tau_min = -mu (X + Y) f_z + |Y f_x - mu tau_x| + |X f_y - mu tau_y|
    tau_max = +mu (X + Y) f_z - |Y f_x + mu tau_x| - |X f_y + mu tau_y|

Friction is reported on the resultant (|f_t| <= mu f_z, the circular cone, which the pyramid's
sides touch); the yaw bound is the pyramid's closed form above. A minimum normal force
(`contact.min_normal_force`, a fraction of the body weight) keeps a contact from being "held" by
a vanishing load.

Support areas (decision, docs/contact.md): the flat foot's sole runs from the heel A10/A11 to the toe
tip, d10 + l_toe along the foot, breadth b = `foot_breadth` h (0.055 h, Drillis & Contini as
tabulated by Winter, "Biomechanics and Motor Control of Human Movement", table 4.1), centred on the
foot's long axis. The toe segment beyond the toe joint O12/O13 (l_toe = `toe_length` d10) is not in
the thesis's tables. The pivoting foot of double support stands on its toe segment only, the
rectangle from the toe joint line to the toe tip.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import numpy as np

from ..model.phases import SIDES

# Why a contact is not feasible, in the order they are checked (the first one is named).
CONDITIONS = ("normal_force", "cop", "friction", "yaw")


@dataclass(frozen=True)
class FootGeometry:
    """The sole of a foot in its own frame (origin at the heel on the ground, x forward) [m]."""

    heel_to_toe_joint: float     # d10
    toe_length: float            # l_toe, toe joint to toe tip
    breadth: float               # b

    @classmethod
    def from_config(cls, d_foot: float, height: float, contact: dict) -> "FootGeometry":
        return cls(heel_to_toe_joint=float(d_foot), toe_length=float(contact["toe_length"]) * float(d_foot),
                   breadth=float(contact["foot_breadth"]) * float(height))

    def sole(self) -> tuple[float, float, float]:
        """(centre x from the heel, half-length X, half-width Y) of the whole sole."""
        length = self.heel_to_toe_joint + self.toe_length
        return 0.5 * length, 0.5 * length, 0.5 * self.breadth

    def toe_pad(self) -> tuple[float, float, float]:
        """(centre x from the heel, X, Y) of the toe segment's sole (toe joint to toe tip)."""
        return self.heel_to_toe_joint + 0.5 * self.toe_length, 0.5 * self.toe_length, 0.5 * self.breadth


class SupportRectangle(NamedTuple):
    """A support rectangle on the ground: centre [m] and the foot's heading (x axis) in the world.
    (A named tuple: one is built per foot and tick.)"""

    centre: np.ndarray           # (3,), on the ground plane
    heading: np.ndarray          # (2,), unit vector of the rectangle's x axis in the world xy plane
    half_length: float           # X
    half_width: float            # Y

    def corners(self) -> np.ndarray:
        """(4, 3) corners in the world, counter-clockwise from the rear right."""
        cx, cy = self.heading
        c = np.asarray(self.centre, dtype=float)
        ex = np.array([cx, cy, 0.0]) * self.half_length
        ey = np.array([-cy, cx, 0.0]) * self.half_width
        return np.array([c - ex - ey, c + ex - ey, c + ex + ey, c - ex + ey])


def rectangle_frame(x0, y0, r00, r10, centre_x):
    """(centre x, centre y, cos, sin) of the rectangle `centre_x` ahead of the ground point (x0, y0)
    along a body's x axis, whose world direction starts (r00, r10, ...): the heading is its
    horizontal part, normalised. Scalars only: kernels.contact_rows compiles it."""
    norm = math.hypot(r00, r10)
    c, s = r00 / norm, r10 / norm
    return x0 + centre_x * c, y0 + centre_x * s, c, s


def support_rectangle(origin, rotation, centre_x: float, half_length: float, half_width: float) -> SupportRectangle:
    """The rectangle `centre_x` ahead of `origin` along the body's x axis (`rotation`: body to world)."""
    x, y, c, s = rectangle_frame(float(origin[0]), float(origin[1]), float(rotation[0][0]), float(rotation[1][0]),
                                 centre_x)
    return SupportRectangle((x, y, 0.0), (c, s), float(half_length), float(half_width))


class ContactState(NamedTuple):
    """The contact conditions of one foot at one tick (ground on foot; fractions <= 1 are feasible)."""

    normal_force: float          # f_z [N]
    cop: np.ndarray              # (3,) centre of pressure, world [m]
    cop_margin: float            # distance of the CoP to the nearest edge line, negative outside [m]
    friction_demand: float       # |f_t| / (mu f_z)
    yaw_demand: float            # tau_z / tau_max (tau_z >= 0) or tau_z / tau_min (< 0); inf when no bound
    tau_z_bounds: tuple          # (tau_min, tau_max) [N m]
    violated: str                # "" or the first of CONDITIONS that fails
    area: SupportRectangle | None = None

    @property
    def feasible(self) -> bool:
        return not self.violated


def wrench_at_centre(k0, k1, k2, c, s, f0, f1, f2, m_cop0, m_cop1, m_cop2, p0, p1, p2):
    """(fx, fy, fz, tx, ty, tz): the world force f, moment about the CoP and CoP p moved to the
    centre k and turned into the frame of heading (c, s): tau = m_cop + (p - k) x f. Scalars only:
    kernels.contact_rows compiles it."""
    r0, r1, r2 = p0 - k0, p1 - k1, p2 - k2
    m0 = m_cop0 + r1 * f2 - r2 * f1
    m1 = m_cop1 + r2 * f0 - r0 * f2
    m2 = m_cop2 + r0 * f1 - r1 * f0
    return c * f0 + s * f1, -s * f0 + c * f1, f2, c * m0 + s * m1, -s * m0 + c * m1, m2


def _local_wrench(rect: SupportRectangle, f0, f1, f2, m_cop0, m_cop1, m_cop2, p0, p1, p2) -> tuple:
    """wrench_at_centre on `rect` from floats: the hot path of contact_state (one call per foot and tick)."""
    centre = rect.centre
    c, s = rect.heading
    return wrench_at_centre(centre[0], centre[1], centre[2], c, s, f0, f1, f2, m_cop0, m_cop1, m_cop2, p0, p1, p2)


def _floats(v) -> list:
    return v.tolist() if isinstance(v, np.ndarray) else [float(x) for x in v]


def local_wrench(rect: SupportRectangle, force, moment_about_cop, cop) -> tuple[np.ndarray, np.ndarray]:
    """The ground's wrench on the foot at the rectangle's centre, in the rectangle's frame:
    (f, tau), tau = m_cop + (cop - centre) x f."""
    w = _local_wrench(rect, *_floats(force), *_floats(moment_about_cop), *_floats(cop))
    return np.array(w[:3]), np.array(w[3:])


def yaw_torque_bounds(f, tau, X: float, Y: float, mu: float) -> tuple[float, float]:
    """(tau_min, tau_max) of the closed form (Caron et al. 2015) for the local wrench (f, tau)."""
    fx, fy, fz = (float(v) for v in f)
    return _yaw_bounds(fx, fy, fz, float(tau[0]), float(tau[1]), X, Y, mu)


def _yaw_bounds(fx, fy, fz, tx, ty, X, Y, mu) -> tuple[float, float]:
    return (-mu * (X + Y) * fz + abs(Y * fx - mu * tx) + abs(X * fy - mu * ty),
            mu * (X + Y) * fz - abs(Y * fx + mu * tx) - abs(X * fy + mu * ty))


def contact_state(rect: SupportRectangle, force, moment_about_cop, cop, mu: float,
                  min_normal_force: float) -> ContactState:
    """Check the ground's wrench on a foot (force, moment about the CoP, the CoP on the ground plane,
    all world frame) against `rect`."""
    return _contact_state(rect, _floats(force), _floats(moment_about_cop), cop, _floats(cop), mu,
                          min_normal_force)


def wrench_conditions(fx, fy, fz, tx, ty, tz, X, Y, mu, min_normal_force):
    """The conditions of the local wrench (f, tau) at the centre of a rectangle X x Y: (CoP margin
    [m], friction demand, yaw demand, tau_min, tau_max, violation code: 0 feasible, else 1 + the
    index in CONDITIONS of the first that fails). Scalars only: kernels.contact_rows compiles it."""
    # CoP in the rectangle's frame from the wrench at the centre (tau_x = y f_z, tau_y = -x f_z)
    if fz > 0.0:
        px, py = -ty / fz, tx / fz
        margin = min(X - abs(px), Y - abs(py))
        friction = math.hypot(fx, fy) / (mu * fz)
    else:
        margin, friction = -math.inf, math.inf
    tau_min, tau_max = _yaw_bounds(fx, fy, fz, tx, ty, X, Y, mu)
    if tz >= 0.0:
        yaw = tz / tau_max if tau_max > 0.0 else (0.0 if tz == 0.0 else math.inf)
    else:
        yaw = tz / tau_min if tau_min < 0.0 else math.inf
    if fz < min_normal_force:
        code = 1
    elif margin < 0.0:
        code = 2
    elif friction > 1.0:
        code = 3
    elif yaw > 1.0:
        code = 4
    else:
        code = 0
    return margin, friction, yaw, tau_min, tau_max, code


def _contact_state(rect, force, moment, cop, cop_floats, mu, min_normal_force) -> ContactState:
    fx, fy, fz, tx, ty, tz = _local_wrench(rect, *force, *moment, *cop_floats)
    margin, friction, yaw, tau_min, tau_max, code = wrench_conditions(fx, fy, fz, tx, ty, tz, rect.half_length,
                                                                      rect.half_width, mu, min_normal_force)
    return ContactState(fz, cop, margin, friction, yaw, (tau_min, tau_max), violation_name(code), rect)


def violation_name(code) -> str:
    """The condition of a violation code (wrench_conditions, the recorded rows): "" for 0 (feasible)."""
    return CONDITIONS[int(code) - 1] if code else ""


def describe_violation(state: ContactState, mu: float, min_normal_force: float) -> str:
    """One line naming the violated condition and by how much."""
    if state.violated == "normal_force":
        return f"normal force {state.normal_force:.1f} N below the minimum {min_normal_force:.1f} N"
    if state.violated == "cop":
        return f"centre of pressure {-state.cop_margin * 1000:.1f} mm outside the support area"
    if state.violated == "friction":
        return f"friction demand {state.friction_demand:.2f} x what mu = {mu:g} holds"
    if state.violated == "yaw":
        return (f"yaw-torque demand {state.yaw_demand:.2f} x its bound "
                f"[{state.tau_z_bounds[0]:.1f}, {state.tau_z_bounds[1]:.1f}] N m")
    return "feasible"


class ContactModel:
    """The support rectangle of every foot in contact and its conditions, for one walker.

    contact: the `contact` config section (mu, foot_breadth, toe_length, min_normal_force as a
    fraction of the body weight); heel_contact_height: a heel this low is on the ground (the phase
    selector's phase_selector.heel_contact_height)."""

    def __init__(self, params, contact: dict, heel_contact_height: float):
        self.geometry = FootGeometry.from_config(params.d_foot, params.height, contact)
        self.mu = float(contact["mu"])
        self.min_normal_force = float(contact["min_normal_force"]) * params.weight
        self.a_ankle = float(params.a_ankle)
        self.heel_contact_height = float(heel_contact_height)
        self._sole = self.geometry.sole()
        cx, X, Y = self.geometry.toe_pad()
        self._toe_pad = (cx - self.geometry.heel_to_toe_joint, X, Y)   # from the toe joint
        self._row_args: dict = {}      # (phase id, pivot on its sole) -> the kernel's feet
        from . import kernels          # here, not at the top: the JIT kernels compile this module's wrench_conditions
        self._rows_kernel = kernels.contact_rows

    def sole(self, kin, foot: int) -> SupportRectangle:
        """The whole sole of foot body `foot` (10, 11) as it stands."""
        return support_rectangle(kin.point(foot, (0.0, 0.0, -self.a_ankle)), kin.rotation(foot), *self._sole)

    def toe_pad(self, kin, toe: int) -> SupportRectangle:
        """The toe segment's sole of toe body `toe` (12, 13), whose frame sits at the toe joint at sole
        level (the pad's centre is measured from the heel, hence the shift by d10)."""
        return support_rectangle(kin.origin(toe), kin.rotation(toe), *self._toe_pad)

    def rectangles(self, kin, phase, pivot_heel=None) -> dict[str, SupportRectangle]:
        """The flat foot's sole and, in double support, the pivoting foot's: its whole sole while its
        heel rests on the ground, its toe pad once the heel is up (pivot_on_sole; `phase`: a
        model.phases.Phase, `kin`: the kinematics of its chain, with velocities; `pivot_heel`: the
        pivoting heel's (height, vertical speed) when the caller has them, else pivot_heel_state).
        The soles are read from the kinematics' arrays (the plant's per-tick path; equal to `sole`)."""
        R, P, index = kin.R, kin.P, kin.index
        a = -self.a_ankle
        i = index[phase.flat_foot]
        out = {phase.flat_side: _sole_rectangle(R[i], P[i], a, *self._sole)}
        if phase.double_support:
            i = index[phase.swing_foot]
            out[phase.swing_side] = (_sole_rectangle(R[i], P[i], a, *self._sole)
                                     if self._pivot_on_sole(kin, phase, pivot_heel)
                                     else self.toe_pad(kin, phase.swing_toe))
        return out

    def _pivot_on_sole(self, kin, phase, pivot_heel=None) -> bool:
        """pivot_on_sole for double support's pivoting heel (its (height, vertical speed) given, or
        read from `kin`)."""
        heel = pivot_heel_state(kin, phase, self.a_ankle) if pivot_heel is None else pivot_heel
        return pivot_on_sole(*heel, self.heel_contact_height)

    def rows(self, kin, phase, ground: np.ndarray, pivot_heel=None) -> np.ndarray:
        """contact_rows(evaluate(...)) in one kernel call (kernels.contact_rows; the plant's per-tick
        path): `ground` (2, 9) the ground's (force, moment about the CoP, CoP; world) on the flat
        foot and, in double support, on the pivoting foot; `pivot_heel` as in `rectangles`."""
        on_sole = phase.double_support and self._pivot_on_sole(kin, phase, pivot_heel)
        args = self._row_args.get((phase.id, on_sole))
        if args is None:
            args = self._row_args[(phase.id, on_sole)] = self._kernel_feet(kin, phase, on_sole)
        out = np.empty((2, len(FIELDS)))
        self._rows_kernel(kin.R, kin.P, *args, ground, self.mu, self.min_normal_force, out)
        return out

    def _kernel_feet(self, kin, phase, on_sole: bool) -> tuple:
        """(bodies, heel offsets, rectangles, rows) of kernels.contact_rows for a phase's chain: the
        flat foot's sole, then (double support) the pivoting foot's sole or toe pad, as `rectangles`."""
        index, a = kin.index, -self.a_ankle
        bodies, offsets, rects, rows = [index[phase.flat_foot], -1], [a, 0.0], [self._sole, self._sole], \
            [SIDES.index(phase.flat_side), 0]
        if phase.double_support:
            rows[1] = SIDES.index(phase.swing_side)
            if on_sole:
                bodies[1] = index[phase.swing_foot]
                offsets[1] = a
            else:                      # the toe's frame sits at the toe joint on the sole: no offset
                bodies[1] = index[phase.swing_toe]
                rects[1] = self._toe_pad
        return (np.array(bodies, dtype=np.int64), np.array(offsets, dtype=float), np.array(rects, dtype=float),
                np.array(rows, dtype=np.int64))

    def evaluate(self, kin, phase, ground: dict, pivot_heel=None) -> dict[str, ContactState]:
        """side -> ContactState of every foot in contact (`ground`: side -> GroundWrench) on its
        rectangle of `rectangles`."""
        mu, fmin = self.mu, self.min_normal_force
        out = {}
        for side, rect in self.rectangles(kin, phase, pivot_heel).items():
            w = ground[side]
            out[side] = _contact_state(rect, w.force.tolist(), w.moment.tolist(), w.cop, w.cop.tolist(), mu, fmin)
        return out


# Below this upward speed a heel on the ground is at rest (the integration's drift at rest is
# ~0.02 mm/s; a heel the gait lifts leaves at >= 5 mm/s from its first tick) [m/s].
HEEL_REST_SPEED = 1e-3


def pivot_on_sole(heel_z: float, heel_vz: float, heel_contact_height: float) -> bool:
    """The support rule of double support's pivoting foot: its whole sole while its heel rests on
    the ground (height z <= heel_contact_height [m], the phase selector's, and not rising: vertical
    speed <= HEEL_REST_SPEED), else its toe pad. A rising heel is leaving the ground, so the sole
    behind the toe joint can carry nothing however low it still is. The plant checks by this rule
    and the contact QP (control/contact_distribution.py) plans by it."""
    return heel_z <= heel_contact_height and heel_vz <= HEEL_REST_SPEED


def pivot_heel_state(kin, phase, a_ankle: float) -> tuple[float, float]:
    """(height [m], vertical speed [m/s]) of double support's pivoting heel (the swing foot's heel
    point) in kinematics `kin` (built with velocities)."""
    x = kin.point(phase.swing_foot, (0.0, 0.0, -a_ankle))
    return float(x[2]), float(kin.point_velocity(phase.swing_foot, x)[2])


def _sole_rectangle(R, P, a: float, centre_x: float, half_length: float, half_width: float) -> SupportRectangle:
    """ContactModel.sole from a foot's rotation R and origin P: the heel P + R (0, 0, a) is
    P + a R[:, 2] exactly (the other products are zeros), as kin.point computes it."""
    (r00, _, r02), (r10, _, r12), (_, _, r22) = R.tolist()
    p0, p1, p2 = P.tolist()
    return support_rectangle((p0 + r02 * a, p1 + r12 * a, p2 + r22 * a), ((r00,), (r10,)), centre_x,
                             half_length, half_width)


# One foot's row in the recorded per-tick contact array (both feet: shape (2, len(FIELDS)),
# left first); every entry NaN while the foot is off the ground.
FIELDS = ("normal_force", "cop_x", "cop_y", "cop_margin", "friction_demand", "yaw_demand", "violation",
          "area_x", "area_y", "area_heading", "area_half_length", "area_half_width")
"""[N], [m], [m], [m], [-], [-], code, then the support rectangle: centre [m], heading [rad], X, Y [m]."""


def rectangle_from_row(row) -> SupportRectangle:
    """The support rectangle stored in a recorded contact row."""
    heading = float(row[FIELDS.index("area_heading")])
    return SupportRectangle(np.array([row[FIELDS.index("area_x")], row[FIELDS.index("area_y")], 0.0]),
                            np.array([math.cos(heading), math.sin(heading)]),
                            float(row[FIELDS.index("area_half_length")]), float(row[FIELDS.index("area_half_width")]))


def contact_rows(contacts: dict) -> np.ndarray:
    """(2, len(FIELDS)): side -> ContactState as the recorded rows; violation = 1 + the index of
    the violated condition in CONDITIONS, 0 when feasible."""
    rows = np.full((2, len(FIELDS)), np.nan)
    for i, side in enumerate(SIDES):
        c = contacts.get(side)
        if c is not None:
            code = CONDITIONS.index(c.violated) + 1 if c.violated else 0
            a = c.area
            rows[i] = (c.normal_force, c.cop[0], c.cop[1], c.cop_margin, c.friction_demand,
                       c.yaw_demand, code, a.centre[0], a.centre[1], math.atan2(a.heading[1], a.heading[0]),
                       a.half_length, a.half_width)
    return rows


def summarize_contacts(phases, rows, body_weight: float, phase_names) -> dict:
    """The contact figures of a run from its per-tick phases (n,) and contact rows (n, 2, FIELDS).

    Per phase: contact ticks (feet in contact summed over ticks), the fraction with the CoP inside,
    the fraction feasible, the smallest CoP margin [m], the largest friction and yaw demands, the
    smallest normal force [BW]. Over the run: the largest change of a foot's normal force from one
    tick to the next [BW], a foot's first and last contact ticks included (off the ground counts
    as 0 N; a foot on the ground at the run's first or last tick stands there before or after it)."""
    phases = np.asarray(phases)
    rows = np.asarray(rows, float)
    out: dict = {"per_phase": {}}
    contact = ~np.isnan(rows[:, :, 0])
    for ph, name in enumerate(phase_names):
        sel = contact & (phases == ph)[:, None]
        if not sel.any():
            continue
        r = rows[sel]
        out["per_phase"][name] = {
            "contact_ticks": int(sel.sum()),
            "cop_inside_fraction": float(np.mean(r[:, 3] >= 0.0)),
            "feasible_fraction": float(np.mean(r[:, 6] == 0)),
            "min_cop_margin_m": float(r[:, 3].min()),
            "max_friction_demand": float(r[:, 4].max()),
            "max_yaw_demand": float(r[:, 5].max()),
            "min_normal_force_bw": float(r[:, 0].min() / body_weight),
        }
    load = np.where(contact, rows[:, :, 0], 0.0) / body_weight
    padded = np.vstack([load[:1], load, load[-1:]])
    out["max_load_change_bw_per_tick"] = float(np.abs(np.diff(padded, axis=0)).max()) if len(load) else 0.0
    feasible = contact & (rows[:, :, 6] == 0)
    out["contact_ticks"] = int(contact.sum())
    out["feasible_fraction"] = float(feasible.sum() / contact.sum()) if contact.any() else 1.0
    first_bad = np.argwhere(contact & (rows[:, :, 6] > 0))
    out["first_violation_tick"] = int(first_bad[0, 0]) if len(first_bad) else None
    return out
