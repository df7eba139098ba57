"""The feasible gait's references (`gait.reference: preview`; docs/contact.md, "Single support
and transitions").

The whole-body mass centre follows the cart-table preview trajectory (gait/preview.py) over the
ZMP plan of the footsteps; the stance foot's CoP is then the ZMP of the motion, which the plan
keeps inside the sole. Outputs (labels; the OPC builds their Jacobians, control/opc.py):

  SS: com.x com.y O1.z hat.x hat.y heel.x heel.y heel.z foot.pitch foot.roll      (10 = joints)
  DS: com.x com.y O1.z hat.x hat.y heel.z                                        (5 DoF + 1)

com = the whole-body mass centre; O1.z the pelvis height (`o1_height`); hat = G1 - O1 in x, y
(0: HAT upright); heel = the swing heel (DS: the pivoting heel's height, a low-weight term as in
the thesis gait: at zero roll angles the pivot leg has one more degree of freedom, its heel rise,
that the other outputs leave free, see docs/contact.md); foot.pitch = z(toe joint) - z(heel) and foot.roll =
z(heel + d10 y_foot) - z(heel) of the swing foot (0 = flat, so it lands flat).

The preview trajectory is re-planned at every phase start from the cart state of that tick (so
the CoM reference is continuous whatever tick the selector switches on) and the feet where they
are: the swing heel lands `step_length` ahead of the stance heel, on its lift-off y, after
`t_ss`. Its path is the thesis-style path of gait/reference.py in time, s = tau / t_ss.
"""
from __future__ import annotations

import numpy as np

from ..model.names import KEY_POINTS
from ..model.phases import Phase, is_double_support, phase_id
from . import kernels
from .phase_selector import PhaseSelector
from .preview import CartTablePreview, nominal_segments, zmp_plan
from .reference import Reference
from .scaling import scaled_gait
from .swing import BUMP_MAX, RISE_END, reach

SS_LABELS = ("com.x", "com.y", "O1.z", "hat.x", "hat.y", "heel.x", "heel.y", "heel.z",
             "foot.pitch", "foot.roll")
DS_LABELS = ("com.x", "com.y", "O1.z", "hat.x", "hat.y", "heel.z")
I_O1 = KEY_POINTS.index("O1")


def start_mass_centre(model, simulation: dict, gait: dict):
    """(position, velocity) of the whole-body mass centre in the plant's starting posture."""
    from ..dynamics.plant import Plant
    plant = Plant(model, simulation, gait)
    kin = plant.kinematics()
    M = 0.0
    c = np.zeros(3)
    v = np.zeros(3)
    for b in model.chain(plant.phase).bodies:
        body = model.bodies[b]
        if body.mass > 0.0:
            x = kin.point(b, body.com)
            c += body.mass * x
            v += body.mass * kin.point_velocity(b, x)
            M += body.mass
    return c / M, v / M


class PreviewReferenceGenerator:
    """Same interface as gait.reference.ReferenceGenerator (update, desired_now, reset)."""

    def __init__(self, gait: dict, opc: dict, dt: float, d10: float, gravity: float,
                 start_com, start_com_velocity, swing_zmp_gain: float = 0.0,
                 contact_height: float = 0.001):
        self.dt = float(dt)
        self.dt_ss = float(opc["dt_ss"])
        self.dt_ds = float(opc["dt_ds"])
        self.o1_height = float(gait["o1_height"])
        self.swing_height = float(gait["swing_height"])
        self.touchdown_depth = float(gait["touchdown_depth"])
        self.flat_by = float(gait["swing_flat_by"])
        self.swing_ramp = float(gait["swing_ramp"])
        self.heel_rise = float(gait["heel_rise"])
        self.heel_rise_delay = float(gait["heel_rise_delay"])
        self.plan = {"t_ss": float(gait["t_ss"]), "t_ds": float(gait["t_ds"]),
                     "step_length": float(gait["footstep_length"]), "d10": float(d10),
                     "zmp_heel": float(gait["zmp_heel"]), "zmp_toe": float(gait["zmp_toe"]),
                     "ds_zmp_settle": float(gait["ds_zmp_settle"])}
        self.start_com = np.array(start_com, float)
        self.start_com_velocity = np.array(start_com_velocity, float)
        self.preview = CartTablePreview(float(self.start_com[2]), gravity, self.dt,
                                        float(gait["preview_time"]), 1.0, float(gait["preview_r"]))
        # the horizon of one phase's trajectory: three planned phases (the selector ends a phase
        # within a tick or two of its plan; beyond this the reference holds its last sample)
        self.horizon = int(round(3 * max(self.plan["t_ss"], self.plan["t_ds"]) / self.dt)) + 10
        # the swing leg's share of the ZMP (the cart-table leaves it out): -k a_heel,x, with the
        # nominal swing's heel acceleration over single support (see swing_zmp_gain)
        self.swing_zmp_gain = float(swing_zmp_gain)
        self.s_touchdown = self._touchdown_s(float(contact_height))
        self.swing_accel = self._nominal_swing_acceleration(float(opc["dt_ss"]))
        self.reset()

    def _touchdown_s(self, contact_height: float) -> float:
        """s at which the swing heel's path comes down through `contact_height` (past the rise, the
        path's height is H (1 - s)^4 - delta reach(s))."""
        H = self.swing_height / BUMP_MAX
        grid = np.linspace(RISE_END, 1.0, 20001)
        z = H * (1 - grid) ** 4 - self.touchdown_depth * np.array([reach(g, self.swing_ramp)[0] for g in grid])
        below = np.flatnonzero(z <= contact_height)
        return float(grid[below[0]]) if below.size else 1.0

    def _nominal_swing_acceleration(self, dt_ss: float) -> np.ndarray:
        """Heel x acceleration of the nominal swing (2 footstep lengths, from rest) per tick of SS."""
        T = self.plan["t_ss"] / self.s_touchdown
        n = int(round(T / self.dt)) + 1
        L = 2.0 * self.plan["step_length"]
        x = np.array([L * reach(min(k * self.dt / T, 1.0), self.swing_ramp)[0] for k in range(-1, n + 2)])
        return (x[2:] - 2.0 * x[1:-1] + x[:-2]) / self.dt ** 2          # at k = 0 .. n

    def reset(self):
        self.phase = None
        self.t0 = 0.0
        self.traj = None
        self.start = None
        self.start_velocity = None
        self._swing = None

    def _cart_state(self, t: float) -> np.ndarray:
        """(3, 2) cart state (c, c', c'') of x and y at tick time t."""
        if self.traj is None:
            x = np.zeros((3, 2))
            x[0] = self.start_com[:2]
            x[1] = self.start_com_velocity[:2]
            return x
        k = min(int(round((t - self.t0) / self.dt)), self.traj.shape[0] - 1)
        return self.traj[k].copy()

    def _replan(self, t: float, phase: int, points: np.ndarray) -> None:
        x0 = self._cart_state(t)
        flat = points[Phase.of(phase).flat_heel]
        other = points[Phase.of(phase).swing_heel]
        # the new plan starts where the old one is at this tick (the cart's own ZMP at the start)
        z0 = self.preview.zmp(x0.T) if self.traj is None else self.planned_zmp(t)
        segs = nominal_segments(flat, other, t, is_double_support(phase), z0, self.plan)
        n = self.horizon + self.preview.N + 1
        times = t + self.dt * np.arange(n)
        plan = zmp_plan(times, segs)
        zmp = plan
        if self.swing_zmp_gain:
            # the cart must put its ZMP ahead by k a_heel so the body's ZMP (cart minus the
            # swing leg's angular momentum rate / M g) lands on the plan
            zmp = plan.copy()
            for t0, _, _, _, kind, _ in segs:
                if kind != "linear":
                    continue
                k0 = int(round((t0 - t) / self.dt))
                lo, hi = max(k0, 0), min(k0 + self.swing_accel.shape[0], n)
                if lo < hi:
                    zmp[lo:hi, 0] -= self.swing_zmp_gain * self.swing_accel[lo - k0:hi - k0]
        self.traj = self.preview.run(x0, zmp, self.horizon)
        self.zmp_plan = plan[:self.horizon + 1]
        self.t0 = float(t)

    def update(self, t: float, phase, points: np.ndarray, velocities: np.ndarray) -> Reference:
        ph = phase_id(phase)
        if ph != self.phase:
            self._replan(float(t), ph, np.asarray(points, float))
            self.phase = ph
            self.start = np.array(points, dtype=float)
            self.start_velocity = np.array(velocities, dtype=float)
        return self.evaluate(float(t) - self.t0, ph, self.start, self.start_velocity)

    def desired_now(self, t: float) -> Reference:
        dt = self.dt_ds if is_double_support(self.phase) else self.dt_ss
        return self.evaluate(float(t) - self.t0 - dt, self.phase, self.start, self.start_velocity)

    def planned_zmp(self, t: float) -> np.ndarray:
        """The ZMP plan (x, y) at tick time t of the current phase."""
        k = min(max(int(round((t - self.t0) / self.dt)), 0), self.zmp_plan.shape[0] - 1)
        return self.zmp_plan[k]

    def evaluate(self, tau: float, phase: int, start: np.ndarray, start_velocity: np.ndarray) -> Reference:
        """The references at phase time tau + dt (kernels.ds_reference, kernels.ss_reference: the
        cart state, then the pivoting heel's rise or the swing heel's path and foot pitch)."""
        ph = Phase.of(phase)
        ds = ph.double_support
        dt = self.dt_ds if ds else self.dt_ss
        tp = tau + dt
        k = min(max(int(round(tp / self.dt)), 0), self.traj.shape[0] - 1)
        if ds:
            p, v = np.empty(len(DS_LABELS)), np.empty(len(DS_LABELS))
            kernels.ds_reference(self.traj, k, self.o1_height, tp, self.plan["t_ds"], self.heel_rise_delay,
                                 self.heel_rise, float(start[ph.swing_heel, 2]), p, v)
            return Reference(phase, DS_LABELS, p, v, dt)
        # the path's duration T: the selector sees touchdown when the heel passes the contact height,
        # at s = s_td (about 0.74), and the heel follows the path in time (the OPC reaches p(t + dt)
        # at t + dt), so T = t_ss / s_td lands it at t_ss, as the ZMP plan has it (T = t_ss: 13
        # ticks early)
        if self._swing is None or self._swing[0] is not start:
            T = self.plan["t_ss"] / self.s_touchdown
            rate = 1.0 / T                                    # ds/dt
            h0 = np.array(start[ph.swing_heel], dtype=float)
            self._swing = (start, rate, h0,
                           np.array(start_velocity[ph.swing_heel], dtype=float) / rate,  # in d/ds
                           float(start[ph.flat_heel, 0]) + self.plan["step_length"] - float(h0[0]),
                           float(start[ph.swing_toe_point, 2] - start[ph.swing_heel, 2]),
                           float(start_velocity[ph.swing_toe_point, 2] - start_velocity[ph.swing_heel, 2]) / rate)
        _, rate, h0, hv0, L, pitch0, rate0 = self._swing    # per swing: lift-off state, travel
        p, v = np.empty(len(SS_LABELS)), np.empty(len(SS_LABELS))
        kernels.ss_reference(self.traj, k, self.o1_height, tp, rate, h0, hv0, L, pitch0, rate0, self.swing_ramp,
                             self.swing_height / BUMP_MAX, self.touchdown_depth, self.flat_by, p, v)
        return Reference(phase, SS_LABELS, p, v, dt)


def preview_selector(cfg: dict, model) -> PhaseSelector:
    """The phase selector of the feasible gait: the thesis's rules, with the DS -> SS distance
    heel - O1 <= d taken from the plan (the leading heel minus the mass centre at the planned end
    of double support, ds_exit_gap) instead of phase_selector.heel_o1_distance."""
    gait = scaled_gait(cfg["gait"], model.params.height)
    ref = build_preview_reference(cfg, model, gait)
    d = nominal_exit_gap(ref, float(gait["stance_half_width"]))
    return PhaseSelector(float(cfg["phase_selector"]["heel_contact_height"]), d)


def nominal_exit_gap(ref: "PreviewReferenceGenerator", half_width: float, steps: int = 8) -> float:
    """heel - x_com at the planned end of double support, from the reference generator itself run on
    the nominal gait (feet where the plan puts them, phases switched at their planned times, so its
    own re-planning and swing term are included), after `steps` steps; plus half a tick's advance,
    so the rule heel - O1 <= d fires on the tick nearest the planned end."""
    p = ref.plan
    L, dt = p["step_length"], ref.dt
    n_ds, n_ss = int(round(p["t_ds"] / dt)), int(round(p["t_ss"] / dt))
    pts = np.zeros((6, 3))
    i_left, i_right = KEY_POINTS.index("A10"), KEY_POINTS.index("A11")
    pts[i_left] = (0.0, half_width, 0.0)
    pts[i_right] = (-L, -half_width, 0.0)
    vel = np.zeros((6, 3))
    ref.reset()
    t, gap = 0.0, 0.0
    for k in range(steps):
        lead = i_left if k % 2 == 0 else i_right
        ds_phase = 0 if k % 2 == 0 else 2
        ref.update(t, ds_phase, pts, vel)
        t_end = t + n_ds * dt
        gap = float(pts[lead, 0] - ref._cart_state(t_end)[0, 0])
        t = t_end
        ref.update(t, ds_phase + 1, pts, vel)
        swing = i_right if lead == i_left else i_left
        pts[swing, 0] = pts[lead, 0] + L
        t += n_ss * dt
    ref.reset()
    return gap + 0.5 * L / (p["t_ss"] + p["t_ds"]) * dt


def build_preview_reference(cfg: dict, model, gait: dict) -> "PreviewReferenceGenerator":
    com, com_v = start_mass_centre(model, cfg["simulation"], gait)
    gain = float(gait["swing_zmp_gain"]) * swing_zmp_coefficient(model, float(com[2]), float(gait["o1_height"]))
    return PreviewReferenceGenerator(gait, cfg["opc"], float(cfg["simulation"]["dt"]),
                                     model.params.d_foot, model.params.gravity, com, com_v, gain,
                                     float(cfg["phase_selector"]["heel_contact_height"]))


def swing_zmp_coefficient(model, z_c: float, z_hip: float) -> float:
    """k [s^2] of the swing leg's ZMP shift -k a_heel (docs/contact.md): the leg swings about the hip
    as a pendulum of length l (hip to heel), a point r below the hip accelerating r / l a_heel at
    the height z_hip - r, so its angular momentum rate about the CoM is
    sum_i (m_i r_i (r_i - (z_hip - z_c)) + I_yy,i) a_heel / l, over the ZMP's M g."""
    p = model.params
    ell = p.a_thigh + p.a_shank + p.a_ankle
    parts = ((4, 0.5 * p.a_thigh), (6, p.a_thigh + 0.5 * p.a_shank),
             (10, p.a_thigh + p.a_shank + p.a_ankle * 0.67))
    rate = 0.0
    total = sum(b.mass for b in model.bodies.values())
    for body, r in parts:
        b = model.bodies[body]
        rate += b.mass * r * (r - (z_hip - z_c)) + b.inertia[1]
    return rate / ell / (total * p.gravity)
