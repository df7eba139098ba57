"""What the visualizer draws for one tick, assembled from the plant's and the stages' messages (pure
Python + numpy, no ROS).

A tick's scene needs: the phase (/gait/phase), q (/joint_states), the key points (/plant/key_points),
the reference (/gait/reference), the centres of pressure (/plant/ground_cop), the ground wrench of
every foot whose CoP is finite (/plant/ground_wrench/<side>) and the contact conditions with the
support rectangles (/plant/contact). Messages of different topics may arrive
in any order; `SceneBuilder.put` hands out complete ticks in increasing tick order. A tick that stays
incomplete while newer ones arrive (a message lost, or a visualizer that joined mid-run) is dropped
once it is `window` ticks old; `flush()` draws what is left at the end of the run (ticks with at
least phase, q and key points).

Reference timing. p_des of tick j is the desired value at t_j + Delta t_j (Delta t = prediction
range, in the reference header; dt is the tick period, simulation.dt). The tracking values and the
ghost spheres use the desired value *for the tick's own time*: the one computed Delta t earlier
(tick k - Delta t / dt), as humanoid_gait.runner.metrics compares them; where there is none (the
first ticks of a run, gaps at a change of prediction range) the tracking
reference is NaN and the ghosts fall back to the current p_des.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from humanoid_gait.dynamics.contact import FIELDS as CONTACT_FIELDS
from humanoid_gait.dynamics.contact import rectangle_from_row
from humanoid_gait.model.names import KEY_POINTS
from humanoid_gait.model.phases import Phase
from humanoid_gait.model.tree import WalkerModel

from .skeleton import SIDES, Skeleton, skeleton

REQUIRED = ("phase", "joints", "points", "reference", "cop", "contact")
MINIMAL = ("phase", "joints", "points")
TRACKED = ("O1", "G1", "heel")


@dataclass
class Scene:
    tick: int
    t: float
    phase: int
    skeleton: Skeleton
    points: np.ndarray                         # (6, 3) key points
    ground: dict = field(default_factory=dict)  # side -> (cop (3,), force (3,)) for feet in contact
    supports: dict = field(default_factory=dict)  # side -> (support corners (4, 3), CoP (3,), feasible)
    ghosts: dict = field(default_factory=dict)  # "O1"/"G1" -> desired position (3,)
    swing_path: np.ndarray = field(default_factory=lambda: np.empty((0, 3)))
    tracking: np.ndarray = field(default_factory=lambda: np.full((2, 3, 3), np.nan))  # [ref, actual] x TRACKED x xyz
    partial: bool = False                      # drawn at the end without every input


def reference_points(ref) -> dict:
    """{'O1': xyz, 'G1': xyz, 'heel': xyz} of a Reference; components it does not carry are NaN."""
    out = {name: np.full(3, np.nan) for name in TRACKED}
    for label, value in zip(ref.labels, np.asarray(ref.p_des, dtype=float)):
        name, _, axis = label.partition(".")
        if name in out and axis in ("x", "y", "z"):
            out[name]["xyz".index(axis)] = value
    return out


class SceneBuilder:
    def __init__(self, model: WalkerModel, dt: float, window: int = 50, max_path: int = 2000):
        """`dt`: the tick period, simulation.dt [s]."""
        self.model = model
        self.dt = float(dt)
        self.window = int(window)
        self.max_path = int(max_path)
        self._pending: dict[int, dict] = {}
        self._newest = -1
        self._last_emitted = -1
        self._targets: dict[int, tuple[int, dict]] = {}      # target tick -> (phase, desired points)
        self._path: list = []
        self._path_phase: int | None = None
        self.dropped = 0
        self.emitted = 0

    # input
    def put(self, tick: int, kind: str, value) -> list[Scene]:
        """Store one input of tick `tick` (kind: phase, joints, points, reference, cop, wrench:left,
        wrench:right); returns the scenes that are now complete, in tick order."""
        tick = int(tick)
        if tick <= self._last_emitted:
            return []                       # a late duplicate of a tick already drawn or dropped
        self._pending.setdefault(tick, {})[kind] = value
        self._newest = max(self._newest, tick)
        return self._drain()

    def flush(self) -> list[Scene]:
        """Everything still pending that can be drawn (at least phase, q, key points), in tick order."""
        out = []
        for tick in sorted(self._pending):
            slot = self._pending.pop(tick)
            if all(k in slot for k in MINIMAL):
                out.append(self._scene(tick, slot, partial=not self._complete(slot)))
            else:
                self.dropped += 1
        return out

    @property
    def pending(self) -> int:
        return len(self._pending)

    # assembly
    @staticmethod
    def _complete(slot: dict) -> bool:
        if not all(k in slot for k in REQUIRED):
            return False
        cop = np.asarray(slot["cop"], dtype=float).reshape(2, 3)
        return all(f"wrench:{side}" in slot for i, side in enumerate(SIDES) if np.all(np.isfinite(cop[i])))

    def _drain(self) -> list[Scene]:
        out = []
        while self._pending:
            tick = min(self._pending)
            slot = self._pending[tick]
            if self._complete(slot):
                del self._pending[tick]
                out.append(self._scene(tick, slot))
            elif self._newest - tick > self.window:
                del self._pending[tick]
                self._last_emitted = max(self._last_emitted, tick)
                self.dropped += 1
            else:
                break
        return out

    def _scene(self, tick: int, slot: dict, partial: bool = False) -> Scene:
        self._last_emitted = max(self._last_emitted, tick)
        self.emitted += 1
        phase = int(slot["phase"])
        points = np.asarray(slot["points"], dtype=float).reshape(len(KEY_POINTS), 3)
        scene = Scene(tick=tick, t=tick * self.dt, phase=phase,
                      skeleton=skeleton(self.model, phase, slot["joints"], points), points=points,
                      partial=partial)
        if "cop" in slot:
            cop = np.asarray(slot["cop"], dtype=float).reshape(2, 3)
            for i, side in enumerate(SIDES):
                force = slot.get(f"wrench:{side}")
                if force is not None and np.all(np.isfinite(cop[i])):
                    scene.ground[side] = (cop[i].copy(), np.asarray(force, dtype=float).copy())
        if "contact" in slot:
            rows = np.asarray(slot["contact"], dtype=float).reshape(len(SIDES), len(CONTACT_FIELDS))
            for i, side in enumerate(SIDES):
                if np.isfinite(rows[i, 0]):
                    cop = np.array([rows[i, 1], rows[i, 2], 0.0])
                    scene.supports[side] = (rectangle_from_row(rows[i]).corners(), cop, rows[i, 6] == 0)
        ref = slot.get("reference")
        current = reference_points(ref) if ref is not None else None
        if ref is not None:
            target = tick + int(round(float(ref.dt) / self.dt))
            self._targets[target] = (int(ref.phase), current)
            self._update_path(phase, current)
        for old in [k for k in self._targets if k < tick]:
            del self._targets[old]
        aligned = self._targets.pop(tick, None)
        if aligned is not None:
            ref_phase, desired = aligned
            actual = {"O1": points[KEY_POINTS.index("O1")], "G1": points[KEY_POINTS.index("G1")],
                      "heel": points[Phase.of(ref_phase).swing_heel]}
            for j, name in enumerate(TRACKED):
                scene.tracking[0, j] = desired[name]
                scene.tracking[1, j] = actual[name]
        source = aligned[1] if aligned is not None else current
        if source is not None:
            scene.ghosts = {name: source[name].copy() for name in ("O1", "G1") if np.all(np.isfinite(source[name]))}
        scene.swing_path = np.array(self._path, dtype=float).reshape(-1, 3)
        return scene

    def _update_path(self, phase: int, desired: dict) -> None:
        """The desired heel positions of the current swing (reset when a swing starts; the last swing's
        path stays on show through the double support that follows)."""
        if Phase.of(phase).double_support:
            return
        if phase != self._path_phase:
            self._path, self._path_phase = [], phase
        heel = desired["heel"]
        if np.all(np.isfinite(heel)) and len(self._path) < self.max_path:
            self._path.append(heel.copy())
