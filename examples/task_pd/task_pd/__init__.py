"""task_pd: an acceleration-level control law for humanoid_gait with its own parameters.

Task-space PD on the reference's outputs (a_des = a* + wn^2 e + 2 zeta wn e-dot), resolved into joint
accelerations by a weighted, damped least-squares solve that keeps the double-support loop closure
Phi qdd + gamma = 0 exactly (qdd = qdd_p + N z). The computed-torque stage turns the accelerations
into torques. Install with `pip install .`; run with
`humanoid-gait bringup controller:=task_pd task_pd.wn:=25`.
"""
import numpy as np

from humanoid_gait.control.api import ControlLaw, Parameter


class TaskPD(ControlLaw):
    name = "task_pd"
    command_interface = "acceleration"
    parameters = (
        Parameter("wn", float, 25.0, (0.0, None), "task-error natural frequency [rad/s]"),
        Parameter("zeta", float, 1.0, (0.0, None), "task-error damping ratio"),
        Parameter("damping", float, 0.01, (0.0, None), "damping of the least-squares solve"),
        Parameter("heel_weight", float, 0.05, (0.0, 1.0), "double support: weight of the pivot heel's row"),
        Parameter("posture_gain", float, 10.0, (0.0, None), "null-space joint damping [1/s]"),
    )

    def configure(self, context):
        self.context = context
        self.previous_v = None

    def reset(self, phase):
        self.previous_v = None                  # the reference's layout may change with the phase

    def update(self, tick, t, dt, phase, state, reference):
        ctx, k = self.context, self.context.parameters
        act = ctx.active
        pos, vel, J, bias = ctx.outputs(reference)
        J = J[:, act]
        v_star = np.asarray(reference.v_des, float)
        # feed-forward: the reference velocity's change over the last tick
        a_ff = np.zeros_like(v_star) if self.previous_v is None else (v_star - self.previous_v) / dt
        self.previous_v = v_star
        # the reference holds p*, v* for t + reference.dt: moved back to t
        h = reference.dt
        p_ref = np.asarray(reference.p_des, float) - v_star * h + 0.5 * a_ff * h * h
        v_ref = v_star - a_ff * h
        wn, zeta = k["wn"], k["zeta"]
        a_des = a_ff + wn * wn * (p_ref - pos) + 2.0 * zeta * wn * (v_ref - vel)
        w = np.ones(len(pos))
        n = len(act)
        if ctx.double_support:
            Phi, gamma = ctx.loop_closure()
            U, sv, Vt = np.linalg.svd(Phi[:, act])
            r = int((sv > ctx.rank_tolerance * sv[0]).sum())
            qdd_p = Vt[:r].T @ ((U[:, :r].T @ -gamma) / sv[:r])
            N = Vt[r:].T
            w[-1] = k["heel_weight"]
        else:
            qdd_p, N = np.zeros(n), np.eye(n)
        sw = np.sqrt(w)
        A = sw[:, None] * (J @ N)
        b = sw * (a_des - bias - J @ qdd_p)
        lam2 = k["damping"] ** 2
        z_post = -k["posture_gain"] * (N.T @ state.qd[act])
        z = np.linalg.solve(A.T @ A + lam2 * np.eye(A.shape[1]), A.T @ b + lam2 * z_post)
        u = np.zeros(12)
        u[act] = qdd_p + N @ z
        return u
