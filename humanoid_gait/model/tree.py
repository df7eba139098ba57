"""The kinematic tree of the walker and the four phase chains built from it.

One tree description (bodies, joints, axes, offsets) feeds every phase: a phase only decides
which foot is welded to the ground (the root of its chain) and, in double support, which toe
closes the loop. Frames sit at the proximal joint of each link and are all aligned when every
angle is zero; joint k turns body k relative to its parent by exp(u~ theta_k) (Table 2.3).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from .names import JOINT_NAMES
from .parameters import WalkerParameters
from .phases import PHASE, Phase, phase_id

X = np.array([1.0, 0.0, 0.0])
Y = np.array([0.0, 1.0, 0.0])
Z = np.array([0.0, 0.0, 1.0])


@dataclass(frozen=True)
class Body:
    """Rigid body k of the thesis; mass 0 marks the virtual links 2, 3, 8, 9 and the toes."""

    k: int
    name: str
    mass: float
    com: np.ndarray          # mass centre in the body frame [m]
    inertia: np.ndarray      # principal inertias about the mass centre, body axes [kg m^2]


@dataclass(frozen=True)
class Joint:
    """Revolute joint theta_k between body `parent` and body k (= child)."""

    k: int
    parent: int
    axis: np.ndarray         # unit axis, the same in parent and child frames
    offset: np.ndarray       # joint position in the parent frame [m]

    @property
    def child(self) -> int:
        return self.k


@dataclass(frozen=True)
class PhysicalJoint:
    """A joint as the reaction analysis sees it: the massless zero-length links 2/3 and 8/9
    fold two revolutes into one Hooke joint (hip, ankle).

    The moment the proximal body exerts on the distal one is
    sum_k T_k a_k + sum_i mu_i c_i, with a_k the actuated axes (thetas) and c_i the
    constraint directions no actuator carries (reaction moment components).
    """

    name: str
    proximal: int
    distal: int
    thetas: tuple            # actuated joints, e.g. (2, 4) for the left hip
    point_body: int          # body whose origin is the joint point
    constraint_axes: tuple   # ((body, local axis), ...) of the reaction-moment components


@dataclass(frozen=True)
class ChainStep:
    """One joint of a phase chain, walked from the ground-welded root."""

    k: int                   # theta index
    forward: bool            # True when the chain goes from the anatomical parent to the child
    from_body: int
    to_body: int


class ChainCache:
    """Constants the layers above derive from one chain (kinematic geometry, Newton-Euler layout,
    key-point specs, ...), each built on first use and kept for the chain's life. Created with the
    chain, so a new model never sees another model's constants."""

    __slots__ = ("_values",)

    def __init__(self):
        self._values: dict = {}

    def get(self, key: str, build):
        """The value kept under `key`, built by `build()` the first time."""
        try:
            return self._values[key]
        except KeyError:
            value = self._values[key] = build()
            return value


@dataclass(frozen=True)
class PhaseChain:
    """The serial chain of one phase: from the flat (welded) foot to the other foot (SS) or to
    the toe welded to the ground (DS, loop closure)."""

    phase: int
    root: int                 # welded foot body (10 left, 11 right)
    end: int                  # swing foot (SS) or the ground toe 12/13 (DS)
    steps: tuple              # ChainStep, in order from the root
    moving_bodies: tuple      # massive bodies with Newton-Euler equations, in chain order
    joints: tuple             # PhysicalJoint with reaction unknowns
    closed: bool              # True in double support
    cache: ChainCache = field(default_factory=ChainCache, init=False, repr=False, compare=False)

    @property
    def n(self) -> int:
        return len(self.steps)

    @property
    def thetas(self) -> tuple:
        return tuple(s.k for s in self.steps)

    @cached_property
    def active(self) -> np.ndarray:
        """Indices of the chain's joints into the 12-vector theta2..theta13 (read-only)."""
        active = np.array([s.k - 2 for s in self.steps], dtype=np.int64)
        active.setflags(write=False)
        return active

    @cached_property
    def active_mask(self) -> np.ndarray:
        """12-vector: 1 on the chain's joints, 0 elsewhere (read-only)."""
        mask = np.zeros(12)
        mask[self.active] = 1.0
        mask.setflags(write=False)
        return mask

    @property
    def bodies(self) -> tuple:
        return (self.root,) + tuple(s.to_body for s in self.steps)

    @cached_property
    def body_index(self) -> dict:
        """Body number -> position in the chain (0 = the welded root)."""
        return {b: i for i, b in enumerate(self.bodies)}


@dataclass
class WalkerModel:
    """The walker: parameters, tree and the four phase chains."""

    params: WalkerParameters
    bodies: dict = field(default_factory=dict)
    joints: dict = field(default_factory=dict)
    physical_joints: dict = field(default_factory=dict)
    chains: dict = field(default_factory=dict)

    @classmethod
    def from_parameters(cls, p: WalkerParameters) -> "WalkerModel":
        model = cls(params=p)
        model._build_tree()
        for phase in PHASE:
            model.chains[phase.id] = model._build_chain(phase)
        return model

    # -- tree ---------------------------------------------------------------------------
    def _build_tree(self) -> None:
        p = self.params
        zero = np.zeros(3)
        foot_com = np.array([p.d_foot / 3.0, 0.0, -2.0 * p.a_ankle / 3.0])
        self.bodies[1] = Body(1, "hat", p.m_hat, np.array([0, 0, p.c_hat]), p.inertia_hat)
        for side, (hip, th, sh, ank, ft, toe) in {"left": (2, 4, 6, 8, 10, 12),
                                                 "right": (3, 5, 7, 9, 11, 13)}.items():
            self.bodies[hip] = Body(hip, f"{side}_hip_cross", 0.0, zero, zero)
            self.bodies[th] = Body(th, f"{side}_thigh", p.m_thigh,
                                   np.array([0, 0, -p.c_thigh]), p.inertia_thigh)
            self.bodies[sh] = Body(sh, f"{side}_shank", p.m_shank,
                                   np.array([0, 0, -p.c_shank]), p.inertia_shank)
            self.bodies[ank] = Body(ank, f"{side}_ankle_cross", 0.0, zero, zero)
            self.bodies[ft] = Body(ft, f"{side}_foot", p.m_foot, foot_com, p.inertia_foot)
            self.bodies[toe] = Body(toe, f"{side}_toe", 0.0, zero, zero)
            y_hip = p.a1_half if side == "left" else -p.a1_half   # left hip at +y (erratum 3.3)
            self.joints[hip] = Joint(hip, 1, X, np.array([0.0, y_hip, 0.0]))
            self.joints[th] = Joint(th, hip, Y, zero)
            self.joints[sh] = Joint(sh, th, Y, np.array([0.0, 0.0, -p.a_thigh]))
            self.joints[ank] = Joint(ank, sh, Y, np.array([0.0, 0.0, -p.a_shank]))
            self.joints[ft] = Joint(ft, ank, X, zero)
            self.joints[toe] = Joint(toe, ft, Y, np.array([p.d_foot, 0.0, -p.a_ankle]))
            self.physical_joints[f"{side}_hip"] = PhysicalJoint(
                f"{side}_hip", 1, th, (hip, th), hip, ((hip, Z),))
            self.physical_joints[f"{side}_knee"] = PhysicalJoint(
                f"{side}_knee", th, sh, (sh,), sh, ((sh, X), (sh, Z)))
            self.physical_joints[f"{side}_ankle"] = PhysicalJoint(
                f"{side}_ankle", sh, ft, (ank, ft), ank, ((ank, Z),))
            self.physical_joints[f"{side}_toe"] = PhysicalJoint(
                f"{side}_toe", ft, toe, (toe,), toe, ((toe, X), (toe, Z)))

    def path_to_root(self, body: int) -> list:
        path = [body]
        while path[-1] != 1:
            path.append(self.joints[path[-1]].parent)
        return path

    def _build_chain(self, phase: Phase) -> PhaseChain:
        ds = phase.double_support
        root = phase.flat_foot
        end = phase.swing_toe if ds else phase.swing_foot     # ground toe in DS
        up = self.path_to_root(root)                          # root ... 1
        down = list(reversed(self.path_to_root(end)))         # 1 ... end
        steps = []
        for a, b in zip(up[:-1], up[1:]):                     # child -> parent: reversed joint
            steps.append(ChainStep(a, False, a, b))
        for a, b in zip(down[:-1], down[1:]):                 # parent -> child: forward joint
            steps.append(ChainStep(b, True, a, b))
        moving = tuple(b for b in (root,) + tuple(s.to_body for s in steps)
                       if b != root and self.bodies[b].mass > 0.0)
        names = ["left_hip", "right_hip", "left_knee", "right_knee", "left_ankle", "right_ankle"]
        if ds:
            names.append(f"{phase.swing_side}_toe")           # the pivot foot's welded toe
        joints = tuple(self.physical_joints[n] for n in names)
        return PhaseChain(phase.id, root, end, tuple(steps), moving, joints, ds)

    def chain(self, phase) -> PhaseChain:
        return self.chains[phase_id(phase)]

    @staticmethod
    def joint_names() -> tuple:
        return JOINT_NAMES
