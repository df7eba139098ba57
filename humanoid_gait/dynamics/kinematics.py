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


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for 3-vectors or stacks of them (..., 3); np.cross costs ~20x more per call."""
    a = np.asarray(a)
    b = np.asarray(b)
    a0, a1, a2 = a[..., 0], a[..., 1], a[..., 2]
    b0, b1, b2 = b[..., 0], b[..., 1], b[..., 2]
    out = np.empty(a.shape if a.shape == b.shape else np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a1 * b2 - a2 * b1
    out[..., 1] = a2 * b0 - a0 * b2
    out[..., 2] = a0 * b1 - a1 * b0
    return out


def skew(v: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])


class _ChainGeometry:
    """Per-chain constants of the recursion (axes, offsets, directions)."""

    def __init__(self, model, chain):
        steps = chain.steps
        self.forward = np.array([st.forward for st in steps])
        self.sign = np.where(self.forward, 1.0, -1.0)
        self.axes = np.array([model.joints[st.k].axis for st in steps])
        self.offsets = np.array([model.joints[st.k].offset for st in steps])
        self.is_x = self.axes[:, 0] == 1.0
        if not np.all(self.is_x | (self.axes[:, 1] == 1.0)):
            raise ValueError("the walker's joints turn about x or y only")


_GEOMETRY: dict = {}


def _geometry(model, chain) -> _ChainGeometry:
    key = (id(model), chain.phase)
    geo = _GEOMETRY.get(key)
    if geo is None:
        geo = _GEOMETRY[key] = _ChainGeometry(model, chain)
    return geo


_CACHE: dict = {}
_CACHE_SIZE = 8


def chain_kinematics(model, chain, q, qd=None, root_origin=(0.0, 0.0, 0.0)) -> "ChainKinematics":
    """ChainKinematics, memoised on exact inputs: one tick asks for the same state from the
    selector, the controller, the computed torque and the plant. A result computed with
    velocities also answers a position-only request."""
    q = np.asarray(q, dtype=float)
    root = np.asarray(root_origin, dtype=float)
    idx = chain.active
    base = (id(model), chain.phase, q[idx].tobytes(), root.tobytes())
    if qd is None:
        hit = _CACHE.get(base + (None,)) or next(
            (v for k, v in _CACHE.items() if k[:4] == base), None)
        key = base + (None,)
    else:
        key = base + (np.asarray(qd, dtype=float)[idx].tobytes(),)
        hit = _CACHE.get(key)
    if hit is not None:
        return hit
    kin = ChainKinematics(model, chain, q, qd, root)
    if len(_CACHE) >= _CACHE_SIZE:
        _CACHE.pop(next(iter(_CACHE)))
    _CACHE[key] = kin
    return kin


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
        geo = _geometry(model, chain)
        # relative rotations of all joints at once: exp(+-u~ theta) about x or y
        ang = np.where(geo.forward, self.q_active, -self.q_active)
        c, sn = np.cos(ang), np.sin(ang)
        Rrel = np.zeros((n, 3, 3))
        x, y = geo.is_x, ~geo.is_x
        Rrel[x, 0, 0] = 1.0
        Rrel[x, 1, 1] = c[x]
        Rrel[x, 1, 2] = -sn[x]
        Rrel[x, 2, 1] = sn[x]
        Rrel[x, 2, 2] = c[x]
        Rrel[y, 1, 1] = 1.0
        Rrel[y, 0, 0] = c[y]
        Rrel[y, 0, 2] = sn[y]
        Rrel[y, 2, 0] = -sn[y]
        Rrel[y, 2, 2] = c[y]
        R = np.empty((n + 1, 3, 3))
        R[0] = np.eye(3)
        for i in range(n):                      # the only sequential part: C_{i+1} = C_i e^(u~th)
            R[i + 1] = R[i] @ Rrel[i]
        # joint offsets in the earth frame: forward steps by the parent's frame, reversed
        # steps (walking child -> parent) subtract the offset seen in the new body's frame
        frame = np.where(geo.forward[:, None, None], R[:-1], R[1:])
        step = np.einsum("nij,nj->ni", frame, geo.offsets) * geo.sign[:, None]
        P = np.empty((n + 1, 3))
        P[0] = root_origin
        np.cumsum(step, axis=0, out=P[1:])
        P[1:] += P[0]
        W = np.einsum("nij,nj->ni", R[:-1], geo.axes) * geo.sign[:, None]
        O = np.where(geo.forward[:, None], P[1:], P[:-1])
        self.R, self.P, self.W, self.O = R, P, W, O
        self.index = chain.body_index
        if self.qd_active is not None:
            wq = W * self.qd_active[:, None]
            omega = np.zeros((n + 1, 3))
            omega[1:] = np.cumsum(wq, axis=0)
            self.omega = omega                                   # per chain body
            # v of joint point i: v_{i-1} + omega_i x (o_i - o_{i-1})
            self.v_joint = np.zeros((n, 3))
            self.v_joint[1:] = np.cumsum(cross(omega[1:n], O[1:] - O[:-1]), axis=0)
            self._wdot_q = cross(omega[:-1], wq)              # (omega_{j-1} x w_j) qd_j
            self._alpha_bias = np.zeros((n + 1, 3))
            self._alpha_bias[1:] = np.cumsum(self._wdot_q, axis=0)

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
        return self._alpha_bias[self.index[body]]

    # -- batches (one call for many points; the Newton-Euler assembly uses these) ---------
    def batch_jacobians(self, m: np.ndarray, X: np.ndarray):
        """Point Jacobians (P, 3, n) and, with velocities, bias accelerations (P, 3) of the
        world points X (P, 3) fixed in chain bodies m (P,)."""
        n = self.chain.n
        mask = (np.arange(n)[None, :] < m[:, None])[..., None]      # (P, n, 1)
        D = X[:, None, :] - self.O[None, :, :]                       # (P, n, 3)
        C = cross(self.W[None, :, :], D) * mask
        J = C.transpose(0, 2, 1)
        if self.qd_active is None:
            return J, None
        prev = np.maximum(m - 1, 0)
        vx = self.v_joint[prev] + cross(self.omega[m], X - self.O[prev])
        vx[m == 0] = 0.0
        t1 = cross(self._wdot_q[None, :, :], D)
        t2 = cross(self.W[None, :, :], vx[:, None, :] - self.v_joint[None, :, :])
        t2 *= self.qd_active[None, :, None]
        bias = ((t1 + t2) * mask).sum(axis=1)
        return J, bias

    def batch_angular(self, m: np.ndarray):
        """Angular Jacobians (P, 3, n) and bias accelerations (P, 3) of chain bodies m."""
        n = self.chain.n
        mask = (np.arange(n)[None, :] < m[:, None])[..., None]
        J = (self.W[None, :, :] * mask).transpose(0, 2, 1)
        return J, (None if self.qd_active is None else self._alpha_bias[m])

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
