"""Phase selector (section 4.1): the four rules on heel heights, heel order and heel-O1 gap.

u1, u2: z of A10, A11; u3, u4: x of A10, A11; u5 = u3 - x_O1; u6 = u4 - x_O1.
  1. u1 <= h & u3 > u4 & u5 > d  -> LDS
  2. u5 <= d & u2 > h            -> LSS
  3. u2 <= h & u4 > u3 & u6 > d  -> RDS
  4. u6 <= d & u1 > h            -> RSS
with h = 0.001 m, d = 0.02 m. The rules are tried in this order; when none holds the phase
stays. The selector is a pure function of the key points (and the current phase).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..model.names import KEY_POINTS
from ..model.phases import phase_id

I_O1, I_A10, I_A11 = (KEY_POINTS.index(n) for n in ("O1", "A10", "A11"))


@dataclass(frozen=True)
class PhaseSelector:
    heel_contact_height: float = 0.001
    heel_o1_distance: float = 0.02

    @classmethod
    def from_config(cls, cfg: dict) -> "PhaseSelector":
        return cls(float(cfg["heel_contact_height"]), float(cfg["heel_o1_distance"]))

    def select(self, current_phase, points: np.ndarray) -> int:
        pts = np.asarray(points, dtype=float)
        h, d = self.heel_contact_height, self.heel_o1_distance
        u1, u2 = pts[I_A10, 2], pts[I_A11, 2]
        u3, u4 = pts[I_A10, 0], pts[I_A11, 0]
        u5, u6 = u3 - pts[I_O1, 0], u4 - pts[I_O1, 0]
        if u1 <= h and u3 > u4 and u5 > d:
            return 0
        if u5 <= d and u2 > h:
            return 1
        if u2 <= h and u4 > u3 and u6 > d:
            return 2
        if u6 <= d and u1 > h:
            return 3
        return phase_id(current_phase)
