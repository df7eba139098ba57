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
from . import kernels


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


class ChainGeometry:
    """Per-chain constants of the recursion (axes, offsets, directions)."""

    def __init__(self, model, chain):
        steps = chain.steps
        self.forward = np.array([st.forward for st in steps])
        self.sign = np.where(self.forward, 1.0, -1.0)
        self.axes = np.array([model.joints[st.k].axis for st in steps], dtype=float)
        self.offsets = np.array([model.joints[st.k].offset for st in steps], dtype=float)
        self.is_x = self.axes[:, 0] == 1.0
        if not np.all(self.is_x | (self.axes[:, 1] == 1.0)):
            raise ValueError("the walker's joints turn about x or y only")
        self.active = chain.active
        self.args = (self.forward, self.is_x, self.axes, self.offsets)   # the kernels' `geo`


def chain_geometry(model, chain) -> ChainGeometry:
    """The chain's ChainGeometry, kept in the chain's cache (each model builds its own chains; a
    cache keyed on id(model) would hand a new model the geometry of a collected one)."""
    return chain.cache.get("geometry", lambda: ChainGeometry(model, chain))


_CACHE: dict = {}
_NO_POINTS = np.zeros(0, dtype=np.int64)
_NO_LOCAL = np.zeros((0, 3))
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
    if hit is not None and hit.model is model and hit.chain is chain:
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
        geo = self._geo = chain_geometry(model, chain)
        self.q_active = np.asarray(q, dtype=float)[geo.active]
        self.index = chain.body_index
        self.systems: dict = {}            # gravity -> the Newton-Euler system at this state (newton_euler.assemble)
        if qd is None:
            self.qd_active = None
            self.R, self.P, self.W, self.O = kernels.frames(
                geo.forward, geo.is_x, geo.axes, geo.offsets, self.q_active,
                np.asarray(root_origin, dtype=float))
        else:                              # frames and rates in one call, no points
            self.qd_active = np.asarray(qd, dtype=float)[geo.active]
            self._fill(geo, root_origin, _NO_POINTS, _NO_LOCAL)

    def _fill(self, geo, root_origin, m, local):
        """Frames, rates and the points local (P, 3) of chain bodies m (P,) in one kernel call, into
        arrays allocated here; returns the points' world positions and velocities."""
        n = self.q_active.shape[0]
        empty = np.empty
        self.R, self.P = empty((n + 1, 3, 3)), empty((n + 1, 3))
        self.omega, self.alpha_bias = empty((n + 1, 3)), empty((n + 1, 3))
        self.W, self.O, self.v_joint, self.wdot_q = empty((n, 3)), empty((n, 3)), empty((n, 3)), empty((n, 3))
        X, V = empty((m.shape[0], 3)), empty((m.shape[0], 3))
        kernels.kinematics_with_points(geo.forward, geo.is_x, geo.axes, geo.offsets, self.q_active,
                                       self.qd_active, np.asarray(root_origin, dtype=float), m, local,
                                       self.R, self.P, self.W, self.O, self.omega, self.v_joint, self.wdot_q,
                                       self.alpha_bias, X, V)
        return X, V

    @classmethod
    def with_points(cls, model: WalkerModel, chain: PhaseChain, q, qd, root_origin, m, local):
        """(ChainKinematics at (q, qd) with velocities, world positions (P, 3) and velocities (P, 3)
        of the body-frame points local (P, 3) of chain bodies m): one kernel call, the same numbers
        as the constructor, kin.points and kin.point_velocities."""
        kin = cls.__new__(cls)
        kin.model = model
        kin.chain = chain
        geo = kin._geo = chain_geometry(model, chain)
        kin.q_active = np.asarray(q, dtype=float)[geo.active]
        kin.qd_active = np.asarray(qd, dtype=float)[geo.active]
        X, V = kin._fill(geo, root_origin, m, local)
        kin.index = chain.body_index
        kin.systems = {}
        return kin, X, V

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

    def points(self, m: np.ndarray, local: np.ndarray) -> np.ndarray:
        """World positions (P, 3) of body-frame points local (P, 3) of chain bodies m (P,)."""
        return kernels.body_points(self.R, self.P, m, local)

    # -- Jacobians ----------------------------------------------------------------------
    def angular_jacobian(self, body: int) -> np.ndarray:
        """(3, n): omega_body = J thetad_chain."""
        m = self.index[body]
        J = np.zeros((3, self.chain.n))
        J[:, :m] = self.W[:m].T
        return J

    def point_jacobian(self, body: int, x_world: np.ndarray) -> np.ndarray:
        """(3, n): velocity of the world point x fixed in `body`."""
        return kernels.point_jacobians(self.W, self.O, np.array([self.index[body]]),
                                       np.asarray(x_world, dtype=float).reshape(1, 3))[0]

    # -- velocities and bias accelerations (need qd) --------------------------------------
    def angular_velocity(self, body: int) -> np.ndarray:
        return self.omega[self.index[body]]

    def point_velocity(self, body: int, x_world: np.ndarray) -> np.ndarray:
        return self.point_velocities(np.array([self.index[body]]),
                                     np.asarray(x_world, dtype=float).reshape(1, 3))[0]

    def point_velocities(self, m: np.ndarray, X: np.ndarray) -> np.ndarray:
        """Velocities (P, 3) of the world points X (P, 3) fixed in chain bodies m (P,)."""
        return kernels.point_velocities(self.O, self.omega, self.v_joint, m, X)

    def angular_bias(self, body: int) -> np.ndarray:
        """alpha_body at thetadd = 0."""
        return self.alpha_bias[self.index[body]]

    # -- batches (one call for many points; the Newton-Euler assembly uses these) ---------
    def batch_jacobians(self, m: np.ndarray, X: np.ndarray):
        """Point Jacobians (P, 3, n) and, with velocities, bias accelerations (P, 3) of the
        world points X (P, 3) fixed in chain bodies m (P,)."""
        m = np.asarray(m, dtype=np.int64)
        X = np.asarray(X, dtype=float)
        J = kernels.point_jacobians(self.W, self.O, m, X)
        if self.qd_active is None:
            return J, None
        return J, kernels.point_biases(self.W, self.O, self.omega, self.v_joint, self.wdot_q,
                                       self.qd_active, m, X)

    def point_bias(self, body: int, x_world: np.ndarray) -> np.ndarray:
        """Acceleration of the world point x fixed in `body` at thetadd = 0."""
        return kernels.point_biases(self.W, self.O, self.omega, self.v_joint, self.wdot_q,
                                    self.qd_active, np.array([self.index[body]]),
                                    np.asarray(x_world, dtype=float).reshape(1, 3))[0]
