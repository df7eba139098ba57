"""Names and orderings shared by the core, the nodes and the bags."""

PHASES = ("LDS", "LSS", "RDS", "RSS")
"""Gait phases in cycle order: left-foot-flat double support, left single support, ..."""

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

NEXT_PHASE = {0: 1, 1: 2, 2: 3, 3: 0}


def joint_index(k: int) -> int:
    """Index of theta_k in a 12-vector."""
    if not 2 <= k <= 13:
        raise ValueError(f"joint theta{k} does not exist (theta2..theta13)")
    return k - 2


def phase_id(phase) -> int:
    """Phase id from a name ('LDS') or an id (0..3)."""
    if isinstance(phase, str):
        try:
            return PHASES.index(phase.upper())
        except ValueError:
            raise ValueError(f"unknown phase {phase!r}; expected one of {PHASES}") from None
    p = int(phase)
    if p not in (0, 1, 2, 3) or p != phase:
        raise ValueError(f"unknown phase id {phase!r}; expected 0..3 ({PHASES})")
    return p


def phase_name(phase) -> str:
    return PHASES[phase_id(phase)]


def is_double_support(phase) -> bool:
    return phase_id(phase) in (0, 2)


def flat_side(phase) -> str:
    """'left' for LDS/LSS, 'right' for RDS/RSS."""
    return "left" if phase_id(phase) in (0, 1) else "right"
