"""A Scene as a visualization_msgs/MarkerArray (message types only; no rclpy node here).

Frame "world" (REP-103: x forward, y left, z up, metres), stamp = the tick's sim time. One array per
tick; every marker keeps its (ns, id), so a viewer replaces it in place. Markers that a tick has no
data for (a foot off the ground, no swing path yet) are sent as DELETE.

    ns               id    type               what
    skeleton         0     LINE_LIST          the links (left blue, right orange, pelvis/trunk grey)
    joints           0     SPHERE_LIST        O1, G1, hips, knees, ankles, heels, toe joints
    feet             0, 1  LINE_STRIP         left/right foot triangle heel - toe joint - ankle - heel
    ground_force     0, 1  ARROW              left/right ground reaction at the CoP, 1 m per 1000 N
    ground_force_text 0, 1 TEXT_VIEW_FACING   |F| in N at the arrow's tip
    reference        0, 1  SPHERE             O1 / G1 reference (ghost, semi-transparent)
    swing_heel_path  0     LINE_STRIP         desired heel positions of the current swing
    phase            0     TEXT_VIEW_FACING   phase name and sim time above the walker
"""
from __future__ import annotations

import numpy as np
from builtin_interfaces.msg import Duration
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from humanoid_gait.model.phases import PHASES

from .scene import Scene
from .skeleton import SIDES, ground_arrow

FRAME_ID = "world"
NEWTONS_PER_METRE = 1000.0
NS_PER_S = 1_000_000_000

LEFT = (0.20, 0.55, 1.00, 1.0)
RIGHT = (1.00, 0.50, 0.15, 1.0)
CENTRE = (0.80, 0.80, 0.80, 1.0)
GROUND = (0.15, 0.85, 0.30, 1.0)
TEXT = (1.0, 1.0, 1.0, 1.0)
GHOST = {"O1": (1.0, 0.2, 0.9, 0.35), "G1": (1.0, 0.9, 0.1, 0.35)}
PATH = (0.95, 0.95, 0.30, 0.9)
SIDE_COLOUR = {"left": LEFT, "right": RIGHT}
FEASIBLE = (0.20, 0.90, 0.40, 0.9)        # a support area whose contact conditions hold
INFEASIBLE = (1.00, 0.15, 0.15, 0.9)      # ... one the ground could not hold

LINK_WIDTH = 0.015
JOINT_DIAMETER = 0.035
GHOST_DIAMETER = 0.06
COP_DIAMETER = 0.025
TEXT_HEIGHT = 0.05


def _colour(rgba) -> ColorRGBA:
    return ColorRGBA(r=float(rgba[0]), g=float(rgba[1]), b=float(rgba[2]), a=float(rgba[3]))


def _point(xyz) -> Point:
    return Point(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))


class MarkerBuilder:
    """Builds the MarkerArray of a Scene; the Marker objects are made once and updated each tick."""

    def __init__(self, frame_id: str = FRAME_ID, newtons_per_metre: float = NEWTONS_PER_METRE):
        self.frame_id = frame_id
        self.newtons_per_metre = float(newtons_per_metre)
        self._markers: dict[tuple[str, int], Marker] = {}
        self.array = MarkerArray()
        self._colours = {k: _colour(v) for k, v in
                         {"left": LEFT, "right": RIGHT, "centre": CENTRE}.items()}

    def _marker(self, ns: str, mid: int, mtype: int, scale, rgba) -> Marker:
        m = self._markers.get((ns, mid))
        if m is None:
            m = Marker()
            m.header.frame_id = self.frame_id
            m.ns, m.id, m.type = ns, mid, mtype
            m.pose.orientation.w = 1.0
            m.scale.x, m.scale.y, m.scale.z = map(float, scale)
            m.color = _colour(rgba)
            m.lifetime = Duration(sec=0, nanosec=0)
            m.frame_locked = False
            self._markers[(ns, mid)] = m
        return m

    def build(self, scene: Scene) -> MarkerArray:
        sec, nanosec = divmod(int(round(scene.t * NS_PER_S)), NS_PER_S)
        markers: list[Marker] = []

        def add(m: Marker, action: int = Marker.ADD) -> Marker:
            m.header.stamp.sec, m.header.stamp.nanosec = sec, nanosec
            m.action = action
            markers.append(m)
            return m

        sk = scene.skeleton
        links = self._marker("skeleton", 0, Marker.LINE_LIST, (LINK_WIDTH, 0, 0), CENTRE)
        pts, cols = [], []
        for name, start, end in sk.segments:
            colour = self._colours["left" if name.startswith("left") else
                                   "right" if name.startswith("right") else "centre"]
            pts += [_point(start), _point(end)]
            cols += [colour, colour]
        links.points, links.colors = pts, cols
        add(links)

        joints = self._marker("joints", 0, Marker.SPHERE_LIST, (JOINT_DIAMETER,) * 3, CENTRE)
        joints.points = [_point(xyz) for xyz in sk.joints.values()]
        joints.colors = [self._colours["left" if n.startswith("left") else
                                       "right" if n.startswith("right") else "centre"] for n in sk.joints]
        add(joints)

        for i, side in enumerate(SIDES):
            foot = self._marker("feet", i, Marker.LINE_STRIP, (LINK_WIDTH, 0, 0), SIDE_COLOUR[side])
            heel, toe, ankle = sk.feet[side]
            foot.points = [_point(heel), _point(toe), _point(ankle), _point(heel)]
            add(foot)

        for i, side in enumerate(SIDES):
            arrow = self._marker("ground_force", i, Marker.ARROW, (0.012, 0.03, 0.04), GROUND)
            label = self._marker("ground_force_text", i, Marker.TEXT_VIEW_FACING, (0, 0, TEXT_HEIGHT), TEXT)
            ground = scene.ground.get(side)
            if ground is None:
                add(arrow, Marker.DELETE)
                add(label, Marker.DELETE)
                continue
            cop, force = ground
            start, end = ground_arrow(cop, force, self.newtons_per_metre)
            arrow.points = [_point(start), _point(end)]
            add(arrow)
            label.pose.position = _point(end + np.array([0.0, 0.0, 0.03]))
            label.text = f"{side} {np.linalg.norm(force):.0f} N"
            add(label)

        for i, side in enumerate(SIDES):
            area = self._marker("support_area", i, Marker.LINE_STRIP, (LINK_WIDTH, 0, 0), FEASIBLE)
            cop = self._marker("cop", i, Marker.SPHERE, (COP_DIAMETER,) * 3, FEASIBLE)
            support = scene.supports.get(side)
            if support is None:
                add(area, Marker.DELETE)
                add(cop, Marker.DELETE)
                continue
            corners, where, feasible = support
            colour = _colour(FEASIBLE if feasible else INFEASIBLE)
            area.color = cop.color = colour
            area.points = [_point(xyz) for xyz in corners] + [_point(corners[0])]
            add(area)
            cop.pose.position = _point(where)
            add(cop)

        for i, name in enumerate(("O1", "G1")):
            ghost = self._marker("reference", i, Marker.SPHERE, (GHOST_DIAMETER,) * 3, GHOST[name])
            where = scene.ghosts.get(name)
            if where is None:
                add(ghost, Marker.DELETE)
                continue
            ghost.pose.position = _point(where)
            add(ghost)

        path = self._marker("swing_heel_path", 0, Marker.LINE_STRIP, (0.006, 0, 0), PATH)
        if len(scene.swing_path) >= 2:
            path.points = [_point(xyz) for xyz in scene.swing_path]
            add(path)
        else:
            add(path, Marker.DELETE)

        text = self._marker("phase", 0, Marker.TEXT_VIEW_FACING, (0, 0, 1.5 * TEXT_HEIGHT), TEXT)
        text.pose.position = _point(sk.joints["G1"] + np.array([0.0, 0.0, 0.35]))
        text.text = f"{PHASES[scene.phase]}  t = {scene.t:.2f} s"
        add(text)

        self.array.markers = markers
        return self.array
