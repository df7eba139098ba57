"""The per-tick signals of a run: what the in-process runner records and the bags hold.

Reference layout (REF_LABELS, 9 entries): O1 xyz, heel xyz, G1 xyz. 'heel' is the phase's controlled
heel: the swing heel in single support, the pivot heel in double support (z only; x and y are NaN).
Ground rows (2, 10) per tick, left then right foot: fx fy fz mx my mz copx copy copz contact.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..model.names import JOINT_NAMES, KEY_POINTS
from ..model.phases import SIDES, SWING_HEEL, Phase

REF_LABELS = tuple(f"{p}.{a}" for p in ("O1", "heel", "G1") for a in "xyz")
"""Fixed layout of recorded references: O1, swing (SS) / pivot (DS, z only) heel, G1."""

I_O1, I_G1 = KEY_POINTS.index("O1"), KEY_POINTS.index("G1")


@dataclass
class Record:
    """Per-tick signals of a run (arrays with one row per tick)."""

    joint_names: tuple = JOINT_NAMES
    key_point_names: tuple = KEY_POINTS
    reaction_labels: tuple = ()
    rows: dict = field(default_factory=dict)
    status: str = "ok"
    message: str = ""
    wall_time: float = 0.0
    cycles: int = 0
    body_weight: float = 0.0          # [N], for the contact figures in body weights
    laws: tuple = ()                  # the run's control laws; row "law" is the index of the active one

    def append(self, **signals):
        for k, v in signals.items():
            self.rows.setdefault(k, []).append(v)

    def finish(self):
        for k, v in list(self.rows.items()):
            self.rows[k] = np.asarray(v)
        return self

    def __getitem__(self, key):
        return self.rows[key]

    def __contains__(self, key):
        return key in self.rows

    def save(self, path) -> None:
        """Every signal into one .npz (labels and status alongside)."""
        np.savez_compressed(path, joint_names=np.array(self.joint_names),
                            key_point_names=np.array(self.key_point_names),
                            reaction_labels=np.array(self.reaction_labels),
                            reference_labels=np.array(REF_LABELS), laws=np.array(self.laws),
                            status=self.status, message=self.message, **self.rows)

    @property
    def n_ticks(self) -> int:
        return len(self.rows.get("t", ()))


def padded_reference(ref):
    """Reference -> (p, v) in the fixed 9-layout; entries a phase does not control are NaN (the
    feasible gait's reference holds O1.z and the swing heel of this layout; its whole-body CoM, trunk
    and foot orientation are on /gait/reference)."""
    p, v = np.full(9, np.nan), np.full(9, np.nan)
    keep = [i for i, lab in enumerate(ref.labels) if lab in REF_LABELS]
    idx = [REF_LABELS.index(ref.labels[i]) for i in keep]
    p[idx], v[idx] = np.asarray(ref.p_des)[keep], np.asarray(ref.v_des)[keep]
    return p, v


def actual_outputs(points, phase) -> np.ndarray:
    """O1, the swing/pivot heel and G1 of one tick's (6, 3) key points, in the 9-layout."""
    return np.concatenate([points[I_O1], points[Phase.of(phase).swing_heel], points[I_G1]])


def actual_output_rows(points, phase) -> np.ndarray:
    """(N, 9) actual_outputs of N ticks: points (N, 6, 3), phase (N,) ids."""
    pts = np.asarray(points, float)
    heel = pts[np.arange(len(pts)), np.asarray(SWING_HEEL)[np.asarray(phase).astype(int)]]
    return np.concatenate([pts[:, I_O1], heel, pts[:, I_G1]], axis=1)


def ground_rows(ground: dict) -> np.ndarray:
    """(2, 10) ground rows of one tick from {side: GroundWrench} (zeros for a foot not in contact)."""
    rows = np.zeros((2, 10))
    for i, side in enumerate(SIDES):
        w = ground.get(side)
        if w is not None:
            rows[i] = np.concatenate([w.force, w.moment, w.cop, [1.0]])
    return rows
