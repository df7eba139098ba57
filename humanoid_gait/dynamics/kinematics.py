"""Recursive kinematics of a phase chain (section 3.1), resolved in the earth frame.

Walking the chain from the welded foot, joint j turns the next body by exp(+-u~ theta)
(minus when the chain runs against the anatomical direction, eqs. 3.2, 3.10). With w_j the
signed world axis and o_j the joint point:

    omega_b   = sum_{j <= b} w_j thetad_j                                   (3.5)
    alpha_b   = sum_{j <= b} (w_j thetadd_j + omega_{j-1} x w_j thetad_j)   (3.7)
    v_x       = sum_{j <= b} w_j x (x - o_j) thetad_j                       (3.6)
    a_x       = J_x thetadd + sum_j thetad_j [(omega_{j-1} x w_j) x (x - o_j)
                                             + w_j x (v_x - v_{o_j})]       (3.8, 3.9)

so every acceleration is `J thetadd + bias`, the form the Newton-Euler assembly needs.
"""
from __future__ import annotations

import numpy as np

from ..model.tree import PhaseChain, WalkerModel


def rot(axis: np.ndarray, angle: float) -> np.ndarray:
    """exp(u~ angle) for a unit axis along x or y (the only axes of the walker)."""
    c, s = np.cos(angle), np.sin(angle)
    if axis[0] == 1.0:
        return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    if axis[1] == 1.0:
        return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    u = axis
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + s * k + (1 - c) * k @ k


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors or stacks of them (..., 3); np.cross costs ~20x more per call."""
    a = np.asarray(a)
    b = np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class ChainKinematics:
    """Positions, orientations, Jacobians and bias accelerations of one chain at (q, qd).

    `q`, `qd` are 12-vectors (theta2..theta13); only the chain's joints are read.
    `root_origin` is the world position of the welded foot's frame origin (its ankle);
    the welded foot is flat and faces +x (C = I).
    """

    def __init__(self, model: WalkerModel, chain: PhaseChain, q, qd=None,
                 root_origin=(0.0, 0.0, 0.0)):
        self.model = model
        self.chain = chain
        n = chain.n
        q = np.asarray(q, dtype=float)
        idx = chain.active
        self.q_active = q[idx]
        self.qd_active = None if qd is None else np.asarray(qd, dtype=float)[idx]
        joints = model.joints
        R = np.empty((n + 1, 3, 3))
        P = np.empty((n + 1, 3))
        W = np.empty((n, 3))
        O = np.empty((n, 3))
        R[0] = np.eye(3)
        P[0] = root_origin
        for i, step in enumerate(chain.steps):
            jt = joints[step.k]
            th = self.q_active[i]
            Rp = R[i]
            if step.forward:
                P[i + 1] = P[i] + Rp @ jt.offset
                R[i + 1] = Rp @ rot(jt.axis, th)
                W[i] = Rp @ jt.axis
                O[i] = P[i + 1]
            else:
                R[i + 1] = Rp @ rot(jt.axis, -th)
                P[i + 1] = P[i] - R[i + 1] @ jt.offset
                W[i] = -(Rp @ jt.axis)
                O[i] = P[i]
        self.R, self.P, self.W, self.O = R, P, W, O
        self.index = {b: i for i, b in enumerate(chain.bodies)}
        if self.qd_active is not None:
            wq = W * self.qd_active[:, None]
            omega = np.zeros((n + 1, 3))
            omega[1:] = np.cumsum(wq, axis=0)
            self.omega = omega                                   # per chain body
            # v of each joint point: sum over earlier joints of w x (o_i - o_j) qd_j
            self.v_joint = np.zeros((n, 3))
            for i in range(1, n):
                self.v_joint[i] = self.v_joint[i - 1] + cross(omega[i], O[i] - O[i - 1])
            self._wdot_q = cross(omega[:-1], wq)              # (omega_{j-1} x w_j) qd_j

    # -- positions ----------------------------------------------------------------------
    def rotation(self, body: int) -> np.ndarray:
        return self.R[self.index[body]]

    def origin(self, body: int) -> np.ndarray:
        return self.P[self.index[body]]

    def point(self, body: int, local) -> np.ndarray:
        i = self.index[body]
        return self.P[i] + self.R[i] @ np.asarray(local, dtype=float)

    def com(self, body: int) -> np.ndarray:
        return self.point(body, self.model.bodies[body].com)

    # -- Jacobians ----------------------------------------------------------------------
    def angular_jacobian(self, body: int) -> np.ndarray:
        """(3, n): omega_body = J thetad_chain."""
        m = self.index[body]
        J = np.zeros((3, self.chain.n))
        J[:, :m] = self.W[:m].T
        return J

    def point_jacobian(self, body: int, x_world: np.ndarray) -> np.ndarray:
        """(3, n): velocity of the world point x fixed in `body`."""
        m = self.index[body]
        J = np.zeros((3, self.chain.n))
        J[:, :m] = cross(self.W[:m], x_world - self.O[:m]).T
        return J

    # -- velocities and bias accelerations (need qd) --------------------------------------
    def angular_velocity(self, body: int) -> np.ndarray:
        return self.omega[self.index[body]]

    def point_velocity(self, body: int, x_world: np.ndarray) -> np.ndarray:
        m = self.index[body]
        if m == 0:
            return np.zeros(3)
        return self.v_joint[m - 1] + cross(self.omega[m], x_world - self.O[m - 1])

    def angular_bias(self, body: int) -> np.ndarray:
        """alpha_body at thetadd = 0."""
        m = self.index[body]
        return self._wdot_q[:m].sum(axis=0)

    def point_bias(self, body: int, x_world: np.ndarray) -> np.ndarray:
        """Acceleration of the world point x fixed in `body` at thetadd = 0."""
        m = self.index[body]
        if m == 0:
            return np.zeros(3)
        vx = self.point_velocity(body, x_world)
        qd = self.qd_active[:m, None]
        t1 = cross(self._wdot_q[:m], x_world - self.O[:m])
        t2 = cross(self.W[:m], vx - self.v_joint[:m]) * qd
        return (t1 + t2).sum(axis=0)
