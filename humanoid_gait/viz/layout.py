"""The Foxglove layout of a run (config/foxglove_layout.json), generated from the topic contract so
its topic names and message paths stay the real ones.

    python -m humanoid_gait.viz.layout [out.json]      # default: config/foxglove_layout.json

The file is in the format the Foxglove app exports and imports (Layouts > Import from file):
`configById` (panel id "Type!name" -> config), `layout` (the split tree), `globalVariables`,
`userNodes`, `playbackConfig`. Panel config keys follow foxglove-sdk's `foxglove.layouts` (the app's
own panel schemas). Series are timestamped by receive time = the bag's log time = the sim time.

Panels: a 3-D view of /viz/walker (frame "world"); O1 and G1 reference vs actual (/viz/tracking, at
the tick's own time); joint angles (/joint_states); joint torques (/plant/applied_effort); ground
forces (/plant/ground_wrench/*); and the phase (/gait/phase) as state transitions.
"""
from __future__ import annotations

import json
import sys
from pathlib import Path

from humanoid_gait.model.names import JOINT_LABELS, JOINT_NAMES
from humanoid_gait.model.phases import PHASES

MARKERS = "/viz/walker"
TRACKING = "/viz/tracking"
HEADER = 2                                   # (tick, t) in every Float64MultiArray's padding
TRACKED = ("O1", "G1", "heel")
LEFT, RIGHT = "#3d8bff", "#ff8026"
COLOURS = ("#4e98e2", "#f5774d", "#f7df71", "#61cbff", "#a395e2", "#e2e2e2", "#6bb06b", "#d36bd3",
           "#2ec4b6", "#ff9f1c", "#8ac926", "#ff595e")
LAYOUT_PATH = Path(__file__).resolve().parents[2] / "config" / "foxglove_layout.json"


def tracking_index(kind: str, point: str, axis: str) -> int:
    """data[] index of /viz/tracking: 2 x 3 x 3 = [reference, actual] x [O1, G1, heel] x [x, y, z]."""
    return HEADER + ("reference", "actual").index(kind) * 9 + TRACKED.index(point) * 3 + "xyz".index(axis)


def series(value: str, label: str, color: str | None = None, dashed: bool = False) -> dict:
    out = {"value": value, "enabled": True, "timestampMethod": "receiveTime", "label": label}
    if color:
        out["color"] = color
    if dashed:
        out["lineStyle"] = "dashed"
    return out


def plot(paths: list[dict], y_label: str) -> dict:
    return {"paths": paths, "showXAxisLabels": True, "showYAxisLabels": True, "showLegend": True,
            "legendDisplay": "floating", "showPlotValuesInLegend": True, "isSynced": True,
            "xAxisVal": "timestamp", "sidebarDimension": 240, "yAxisLabel": y_label}


def tracking_plot(point: str) -> dict:
    paths = []
    for axis, color in zip("xyz", ("#ff5c5c", "#5cd65c", "#5c9dff")):
        paths.append(series(f"{TRACKING}.data[{tracking_index('reference', point, axis)}]",
                            f"{point}.{axis} reference", color, dashed=True))
        paths.append(series(f"{TRACKING}.data[{tracking_index('actual', point, axis)}]",
                            f"{point}.{axis} actual", color))
    return plot(paths, "m")


def three_d() -> dict:
    return {
        "cameraState": {"distance": 3.2, "perspective": True, "phi": 62.0, "thetaOffset": 140.0,
                        "target": [0.6, 0.0, 0.5], "targetOffset": [0.0, 0.0, 0.0],
                        "targetOrientation": [0.0, 0.0, 0.0, 1.0], "fovy": 45.0, "near": 0.01, "far": 1000.0},
        "followMode": "follow-none",
        "followTf": "world",
        "fixedFrame": "world",
        "scene": {"enableStats": False, "backgroundColor": "#15151a", "transforms": {"showLabel": False}},
        "transforms": {},
        "topics": {MARKERS: {"visible": True}},
        "layers": {"grid": {"layerId": "foxglove.Grid", "instanceId": "grid", "label": "Ground (z = 0)",
                            "visible": True, "frameId": "world", "frameLocked": True, "size": 6,
                            "divisions": 30, "lineWidth": 1, "color": "#3a3a46",
                            "position": [1.5, 0.0, 0.0], "rotation": [0.0, 0.0, 0.0], "order": 1}},
        "publish": {"type": "point", "poseTopic": "/move_base_simple/goal", "pointTopic": "/clicked_point",
                    "poseEstimateTopic": "/initialpose", "poseEstimateXDeviation": 0.5,
                    "poseEstimateYDeviation": 0.5, "poseEstimateThetaDeviation": 0.26179939},
        "imageMode": {},
    }


def build_layout() -> dict:
    joints = [series(f"/joint_states.position[{i}]", f"{name} {JOINT_LABELS[name]}", COLOURS[i])
              for i, name in enumerate(JOINT_NAMES)]
    torques = [series(f"/plant/applied_effort.effort[{i}]", f"{name} {JOINT_LABELS[name]}", COLOURS[i])
               for i, name in enumerate(JOINT_NAMES)]
    ground = []
    for side, color in (("left", LEFT), ("right", RIGHT)):
        ground.append(series(f"/plant/ground_wrench/{side}.wrench.force.z", f"{side} Fz", color))
        ground.append(series(f"/plant/ground_wrench/{side}.wrench.force.x", f"{side} Fx", color, dashed=True))
    phase_states = {"type": "discrete", "states": [
        {"value": str(i), "label": name, "color": c}
        for i, (name, c) in enumerate(zip(PHASES, ("#3d8bff", "#1c4f99", "#ff8026", "#99501c")))]}
    config = {
        "3D!walker": three_d(),
        "Plot!o1_tracking": tracking_plot("O1"),
        "Plot!g1_tracking": tracking_plot("G1"),
        "Plot!joint_angles": plot(joints, "rad"),
        "Plot!joint_torques": plot(torques, "N m"),
        "Plot!ground_forces": plot(ground, "N"),
        "StateTransitions!phase": {
            "paths": [{"value": "/gait/phase.data[2]", "label": "phase", "enabled": True,
                       "timestampMethod": "receiveTime", "customStates": phase_states}],
            "isSynced": True},
    }
    titles = {"3D!walker": "walker", "Plot!o1_tracking": "O1 reference vs actual",
              "Plot!g1_tracking": "G1 reference vs actual", "Plot!joint_angles": "joint angles",
              "Plot!joint_torques": "joint torques", "Plot!ground_forces": "ground forces",
              "StateTransitions!phase": "phase"}
    for panel_id, title in titles.items():
        config[panel_id]["foxglovePanelTitle"] = title

    def split(direction, first, second, percentage=50.0):
        return {"direction": direction, "first": first, "second": second, "splitPercentage": percentage}

    right = split("column",
                  split("row", "Plot!o1_tracking", "Plot!g1_tracking"),
                  split("column",
                        split("row", "Plot!joint_angles", "Plot!joint_torques"),
                        split("row", "Plot!ground_forces", "StateTransitions!phase"), 55.0),
                  33.0)
    return {"configById": config, "globalVariables": {}, "userNodes": {},
            "playbackConfig": {"speed": 1.0}, "layout": split("row", "3D!walker", right, 45.0)}


def layout_json() -> str:
    return json.dumps(build_layout(), indent=2) + "\n"


def message_paths(layout: dict) -> list[str]:
    """Every message path of the layout's plot and state-transition panels."""
    return [p["value"] for cfg in layout["configById"].values() for p in cfg.get("paths", [])]


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    out = Path(argv[0]) if argv else LAYOUT_PATH
    out.write_text(layout_json())
    print(out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
