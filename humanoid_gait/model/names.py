"""Names and orderings shared by the core, the nodes and the bags (the phases: model/phases.py)."""

JOINT_NAMES = tuple(f"theta{k}" for k in range(2, 14))
"""theta2..theta13 (thesis numbering; even = left, odd = right)."""

JOINT_LABELS = {
    "theta2": "left_hip_roll", "theta3": "right_hip_roll",
    "theta4": "left_hip_pitch", "theta5": "right_hip_pitch",
    "theta6": "left_knee", "theta7": "right_knee",
    "theta8": "left_ankle_pitch", "theta9": "right_ankle_pitch",
    "theta10": "left_ankle_roll", "theta11": "right_ankle_roll",
    "theta12": "left_toe", "theta13": "right_toe",
}

KEY_POINTS = ("O1", "G1", "A10", "A11", "O12", "O13")
"""Pelvis origin, HAT mass centre, left/right heel, left/right toe joint."""


def joint_index(k: int) -> int:
    """Index of theta_k in a 12-vector."""
    if not 2 <= k <= 13:
        raise ValueError(f"joint theta{k} does not exist (theta2..theta13)")
    return k - 2
