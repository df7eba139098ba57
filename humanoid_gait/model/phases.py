"""The four gait phases and what each one means for the feet: the one owner of that knowledge.

In every phase one foot is welded flat to the ground (the root of the phase's chain); the other
foot swings (single support) or pivots about its toe joint, the toe welded (double support).
The cycle is LDS -> LSS -> RDS -> RSS -> LDS (L/R: the flat foot's side; DS/SS: double/single
support). A property of a phase is one field of `Phase`, filled in from `_TABLE` below; every stage
and tool reads it from here (`Phase.of(p).swing_heel`, ...).
"""
from __future__ import annotations

from dataclasses import dataclass

from .names import KEY_POINTS

SIDES = ("left", "right")
FOOT_BODY = {"left": 10, "right": 11}            # thesis body numbers of the feet
TOE_BODY = {"left": 12, "right": 13}             # ... and of the toes (joints theta12, theta13)
HEEL_POINT = {"left": "A10", "right": "A11"}     # key point names of the heels
TOE_POINT = {"left": "O12", "right": "O13"}      # ... and of the toe joints


def other_side(side: str) -> str:
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class Phase:
    """One gait phase. `swing_*` is the foot that is not flat: it swings in single support and
    pivots about its welded toe in double support."""

    id: int                  # 0..3, the order of the cycle (the value on /gait/phase)
    name: str                # LDS, LSS, RDS, RSS
    double_support: bool
    flat_side: str           # side of the foot welded flat to the ground (the chain's root)
    swing_side: str
    flat_foot: int           # body number of the flat foot (10, 11)
    swing_foot: int          # body number of the swing / pivot foot
    swing_toe: int           # body (and joint) number of the swing / pivot foot's toe (12, 13)
    flat_heel: int           # index into KEY_POINTS of the flat foot's heel (A10, A11)
    swing_heel: int          # index into KEY_POINTS of the swing / pivot heel: the controlled heel
    swing_toe_point: int     # index into KEY_POINTS of the swing / pivot foot's toe joint (O12, O13)
    next_id: int             # the phase that follows in the cycle

    @property
    def next(self) -> "Phase":
        return PHASE[self.next_id]

    def chain(self, model):
        """This phase's chain of `model` (a WalkerModel): welded at the flat foot."""
        return model.chains[self.id]

    @staticmethod
    def of(phase) -> "Phase":
        """The Phase of an id (0..3), a name ('LDS') or a Phase."""
        return PHASE[phase_id(phase)]


# name, double support, flat side: in cycle order
_TABLE = (("LDS", True, "left"), ("LSS", False, "left"), ("RDS", True, "right"), ("RSS", False, "right"))


def _phase(i: int, name: str, ds: bool, flat: str) -> Phase:
    swing = other_side(flat)
    return Phase(id=i, name=name, double_support=ds, flat_side=flat, swing_side=swing,
                 flat_foot=FOOT_BODY[flat], swing_foot=FOOT_BODY[swing], swing_toe=TOE_BODY[swing],
                 flat_heel=KEY_POINTS.index(HEEL_POINT[flat]), swing_heel=KEY_POINTS.index(HEEL_POINT[swing]),
                 swing_toe_point=KEY_POINTS.index(TOE_POINT[swing]),
                 next_id=(i + 1) % len(_TABLE))


PHASE = tuple(_phase(i, *row) for i, row in enumerate(_TABLE))
"""Every Phase, indexed by id."""

PHASES = tuple(p.name for p in PHASE)
"""Phase names in cycle order (index = id)."""

DOUBLE_SUPPORT_IDS = tuple(p.id for p in PHASE if p.double_support)
"""Ids of the double-support phases (for masks over per-tick phase arrays: np.isin)."""

SWING_HEEL = tuple(p.swing_heel for p in PHASE)
"""KEY_POINTS index of the swing / pivot heel, indexed by phase id (for per-tick arrays)."""


def phase_id(phase) -> int:
    """Phase id from a name ('LDS'), an id (0..3) or a Phase."""
    if type(phase) is int and 0 <= phase < len(PHASE):     # the common case, asked many times a tick
        return phase
    if isinstance(phase, Phase):
        return phase.id
    if isinstance(phase, str):
        try:
            return PHASES.index(phase.upper())
        except ValueError:
            raise ValueError(f"unknown phase {phase!r}; expected one of {PHASES}") from None
    p = int(phase)
    if not 0 <= p < len(PHASE) or p != phase:
        raise ValueError(f"unknown phase id {phase!r}; expected 0..{len(PHASE) - 1} ({PHASES})")
    return p


def phase_name(phase) -> str:
    return PHASES[phase_id(phase)]


def is_double_support(phase) -> bool:
    return PHASE[phase_id(phase)].double_support

