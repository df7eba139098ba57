"""effort_pd: an effort-level control law for humanoid_gait (the law returns joint torques).

Differential IK turns the reference's task errors into joint targets (q*, qd*) within the loop
closure; a joint PD on them, scaled by the mass matrix and compensated for gravity and the velocity
terms (the context's inverse dynamics), gives the torques. Install with `pip install .`; run with
`humanoid-gait bringup controller:=effort_pd effort_pd.wn:=20`.
"""
import numpy as np

from humanoid_gait.control.api import ControlLaw, Parameter


class EffortPD(ControlLaw):
    name = "effort_pd"
    command_interface = "effort"
    parameters = (
        Parameter("wn", float, 20.0, (0.0, None), "joint PD natural frequency [rad/s]"),
        Parameter("zeta", float, 1.0, (0.0, None), "joint PD damping ratio"),
        Parameter("damping", float, 0.01, (0.0, None), "damping of the differential-IK pseudo-inverse"),
        Parameter("heel_weight", float, 0.05, (0.0, 1.0), "double support: weight of the pivot heel's row"),
    )

    def update(self, tick, t, dt, phase, state, reference):
        ctx, act = self.context, self.context.active
        k = self.context.parameters
        pos, vel, J, _ = ctx.outputs(reference)
        J = J[:, act]
        w = np.ones(len(pos))
        if ctx.double_support:                        # the loop closure: move within its null space
            Phi, _ = ctx.loop_closure()
            _, sv, Vt = np.linalg.svd(Phi[:, act])
            N = Vt[int((sv > ctx.rank_tolerance * sv[0]).sum()):].T
            w[-1] = k["heel_weight"]
        else:
            N = np.eye(len(act))
        sw = np.sqrt(w)[:, None]
        A = sw * (J @ N)
        pinv = N @ A.T @ np.linalg.inv(A @ A.T + k["damping"] ** 2 * np.eye(len(pos))) * sw.T
        # the reference holds p*, v* for t + reference.dt: the target of now is p* - v* dt
        p_now = np.asarray(reference.p_des) - np.asarray(reference.v_des) * reference.dt
        dq = pinv @ (p_now - pos)                     # joint target q* = q + dq
        qd_target = pinv @ np.asarray(reference.v_des)
        wn, zeta = k["wn"], k["zeta"]
        qdd = wn * wn * dq + 2.0 * zeta * wn * (qd_target - state.qd[act])
        if ctx.double_support:
            Phi, gamma = ctx.loop_closure()
            qdd = N @ (N.T @ qdd) - np.linalg.pinv(Phi[:, act]) @ gamma
        u = np.zeros(12)
        u[act] = qdd
        return ctx.inverse_dynamics(u)                # M qdd + gravity and velocity terms
