"""The walker's skeleton from the core's kinematics: pure functions, no ROS.

World frame REP-103 (x forward, y left, z up), metres. The body frames come from the phase chain's
`ChainKinematics` at (phase, q), rooted at the welded foot's ankle, which the key points give
(`root_origin_from_points`: flat heel + a10 z). So the skeleton of a tick is fully determined by what
the plant publishes for it: the phase, the joint angles and the key points.

Segments (name, start, end), with the model's lengths:
    pelvis                 left hip -> right hip                       a1
    trunk                  O1 -> G1                                    c1
    {side}_thigh           hip -> knee                                 a4/a5
    {side}_shank           knee -> ankle                               a6/a7
    {side}_foot_heel       ankle -> heel (A10/A11)                     a10
    {side}_foot_sole       heel -> toe joint (O12/O13)                 d10
    {side}_foot_instep     toe joint -> ankle                          sqrt(a10^2 + d10^2)
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from humanoid_gait.control.opc import root_origin_from_points
from humanoid_gait.dynamics.kinematics import ChainKinematics
from humanoid_gait.model.names import KEY_POINTS
from humanoid_gait.model.phases import SIDES, phase_id
from humanoid_gait.model.tree import WalkerModel

# body numbers per side (thesis numbering): hip cross, thigh, shank, ankle cross, foot
BODIES = {"left": {"hip": 2, "thigh": 4, "shank": 6, "ankle": 8, "foot": 10},
          "right": {"hip": 3, "thigh": 5, "shank": 7, "ankle": 9, "foot": 11}}


@dataclass(frozen=True)
class Skeleton:
    """Every joint point of one posture (world frame, m) and the segments between them."""

    joints: dict            # name -> (3,) e.g. "O1", "G1", "left_hip", "left_knee", "left_ankle", ...
    segments: list          # [(name, start (3,), end (3,)), ...] in the order of the module doc
    feet: dict              # side -> (3, 3): heel, toe joint, ankle


def body_kinematics(model: WalkerModel, phase, q, points) -> ChainKinematics:
    """The phase chain's kinematics at q, with the root (welded ankle) placed from the key points."""
    ph = phase_id(phase)
    root = root_origin_from_points(model, ph, points)
    return ChainKinematics(model, model.chain(ph), np.asarray(q, dtype=float), None, root)


def skeleton(model: WalkerModel, phase, q, points) -> Skeleton:
    kin = body_kinematics(model, phase, q, points)
    p = model.params
    heel_local = (0.0, 0.0, -p.a_ankle)
    toe_local = (p.d_foot, 0.0, -p.a_ankle)
    joints = {"O1": kin.origin(1).copy(), "G1": kin.com(1).copy()}
    feet = {}
    for side in SIDES:
        b = BODIES[side]
        joints[f"{side}_hip"] = kin.origin(b["hip"]).copy()
        joints[f"{side}_knee"] = kin.origin(b["shank"]).copy()
        joints[f"{side}_ankle"] = kin.origin(b["ankle"]).copy()
        joints[f"{side}_heel"] = kin.point(b["foot"], heel_local)
        joints[f"{side}_toe"] = kin.point(b["foot"], toe_local)
        feet[side] = np.stack([joints[f"{side}_heel"], joints[f"{side}_toe"], joints[f"{side}_ankle"]])
    segments = [("pelvis", joints["left_hip"], joints["right_hip"]),
                ("trunk", joints["O1"], joints["G1"])]
    for side in SIDES:
        j = {k: joints[f"{side}_{k}"] for k in ("hip", "knee", "ankle", "heel", "toe")}
        segments += [(f"{side}_thigh", j["hip"], j["knee"]),
                     (f"{side}_shank", j["knee"], j["ankle"]),
                     (f"{side}_foot_heel", j["ankle"], j["heel"]),
                     (f"{side}_foot_sole", j["heel"], j["toe"]),
                     (f"{side}_foot_instep", j["toe"], j["ankle"])]
    return Skeleton(joints=joints, segments=segments, feet=feet)


def skeleton_segments(model: WalkerModel, phase, q, points) -> list:
    """[(name, start xyz, end xyz), ...]: the links of the posture (see the module doc)."""
    return skeleton(model, phase, q, points).segments


def foot_outline(model: WalkerModel, phase, q, points, side: str) -> np.ndarray:
    """(3, 3): the foot's triangle heel, toe joint, ankle (world frame, m)."""
    if side not in SIDES:
        raise ValueError(f"side must be one of {SIDES}, got {side!r}")
    return skeleton(model, phase, q, points).feet[side]


def segment_lengths(model: WalkerModel) -> dict:
    """The model's length of every segment name (m)."""
    p = model.params
    out = {"pelvis": p.a1, "trunk": p.c_hat}
    for side in SIDES:
        out.update({f"{side}_thigh": p.a_thigh, f"{side}_shank": p.a_shank,
                    f"{side}_foot_heel": p.a_ankle, f"{side}_foot_sole": p.d_foot,
                    f"{side}_foot_instep": float(np.hypot(p.a_ankle, p.d_foot))})
    return out


def key_point(points, name: str) -> np.ndarray:
    return np.asarray(points, dtype=float)[KEY_POINTS.index(name)]


def ground_arrow(cop, force, newtons_per_metre: float = 1000.0) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) of a ground-reaction arrow at the centre of pressure: 1 m per `newtons_per_metre`."""
    cop = np.asarray(cop, dtype=float)
    return cop, cop + np.asarray(force, dtype=float) / float(newtons_per_metre)
