"""Figures of a recorded run: phases, distance and speed of O1, peak torques, tracking RMS."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .reader import array_payload, read_messages


def _tracked_point(label: str, phase: int, key_points: tuple[str, ...]) -> tuple[int, int] | None:
    """(key point index, axis) a reference label refers to; 'heel' is the phase's swing/pivot heel."""
    name, _, axis = label.partition(".")
    if axis not in ("x", "y", "z"):
        return None
    if name == "heel":
        from humanoid_gait.model.phases import Phase
        index = Phase.of(phase).swing_heel
    elif name in key_points:
        index = key_points.index(name)
    else:
        return None
    return index, "xyz".index(axis)


def analyze_bag(path: str | Path, tick_period: float = 0.01) -> dict:
    from humanoid_gait.model.names import JOINT_NAMES, KEY_POINTS, PHASES

    topics = ["/gait/phase", "/plant/key_points", "/control/torques", "/gait/reference"]
    msgs = read_messages(path, topics)
    out: dict = {"messages": {t: len(msgs.get(t, [])) for t in topics}}
    phases = [int(array_payload(m)[2].reshape(-1)[0]) for _, m in msgs.get("/gait/phase", [])]
    runs = [p for i, p in enumerate(phases) if i == 0 or p != phases[i - 1]]
    out["phases"] = [PHASES[p] for p in runs]

    points = {}
    for _, m in msgs.get("/plant/key_points", []):
        tick, t, payload, _ = array_payload(m)
        points[tick] = (t, payload[0])                 # positions (payload[1]: velocities)
    if len(points) >= 2:
        first, last = min(points), max(points)
        o1 = KEY_POINTS.index("O1")
        distance = float(points[last][1][o1, 0] - points[first][1][o1, 0])
        duration = points[last][0] - points[first][0]
        out["distance_m"] = distance
        out["speed_m_s"] = distance / duration if duration > 0 else 0.0

    torques = [array_payload(m)[2].reshape(-1) for _, m in msgs.get("/control/torques", [])]
    if torques:
        peak = np.max(np.abs(np.array(torques)), axis=0)
        out["peak_torque_Nm"] = {name: float(v) for name, v in zip(JOINT_NAMES, peak)}

    # p_des of tick k is the desired value at t_k + dt (dt = prediction range, in the header);
    # compare it with the key points at the tick nearest to that time.
    errors: dict[str, list[float]] = {}
    for _, m in msgs.get("/gait/reference", []):
        tick, _, payload, labels = array_payload(m)
        phase, dt = int(m.data[2]), float(m.data[3])
        target = tick + int(round(dt / tick_period))
        if target not in points:
            continue
        actual = points[target][1]
        for j, label in enumerate(labels[1]):
            where = _tracked_point(label, phase, KEY_POINTS)
            if where is not None:
                errors.setdefault(label, []).append(float(payload[0, j] - actual[where]))
    if errors:
        out["tracking_rms_m"] = {k: float(np.sqrt(np.mean(np.square(v)))) for k, v in sorted(errors.items())}
    return out
