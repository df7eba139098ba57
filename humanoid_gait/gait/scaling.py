"""Gait parameters for any body size.

The gait section of the configuration is written for `reference_height` (the thesis's
1.60 m). With `scale_with_height: true` every length is scaled by k = h / h_ref and every
speed and time by sqrt(k) (Froude similarity: the same gait, dynamically similar), so a
1.45 m or 1.90 m walker walks the same pattern in proportion.
"""
from __future__ import annotations

import math

LENGTHS = ("o1_height", "step_length", "swing_height", "swing_advance", "touchdown_depth",
           "heel_rise", "stance_half_width", "start_stride", "start_o1_behind_heel",
           "footstep_length")
SPEEDS = ("speed_ss", "speed_ds", "start_speed")
TIMES = ("heel_rise_time", "speed_blend_time", "t_ss", "t_ds", "preview_time")


def scaled_gait(gait: dict, height: float) -> dict:
    """A copy of the gait section for body height `height` [m]."""
    out = dict(gait)
    if not gait.get("scale_with_height", True):
        return out
    k = float(height) / float(gait["reference_height"])
    for key in LENGTHS:
        out[key] = gait[key] * k
    for key in SPEEDS + TIMES:
        out[key] = gait[key] * math.sqrt(k)
    return out
