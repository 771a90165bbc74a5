"""The scene model as RViz markers (``visualization_msgs/MarkerArray``, published by
:class:`~anticipate.robot.ros2.sensor_network_node.SensorNetworkNode` on ``topics.markers``).

One array per publication: a ``DELETEALL``, then person skeletons (``LINE_LIST`` over
:data:`COCO_SKELETON`), object boxes (``CUBE``) with their ids (``TEXT_VIEW_FACING``), the layout's
slots (a translucent ``CUBE`` of the class's nominal footprint, :data:`~anticipate.furniture.FURNITURE_SIZE`,
and an ``ARROW`` along the slot's x axis) and the anticipated goal (``ARROW``). Every marker
expires after ``lifetime`` s, so a node that stops publishing leaves nothing behind. Pure: message
classes, no node.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from geometry_msgs.msg import Point
from std_msgs.msg import ColorRGBA
from visualization_msgs.msg import Marker, MarkerArray

from anticipate.furniture import FURNITURE_SIZE
from anticipate.robot.ros2.messages import make_header, pose2d_to_pose, sec_to_duration
from anticipate.scene import Layout, ObjectClass, SceneModel

__all__ = ["COCO_SKELETON", "scene_markers"]

COCO_SKELETON: tuple[tuple[int, int], ...] = (
    (15, 13), (13, 11), (16, 14), (14, 12), (11, 12), (5, 11), (6, 12), (5, 6), (5, 7), (6, 8),
    (7, 9), (8, 10), (1, 2), (0, 1), (0, 2), (1, 3), (2, 4), (3, 5), (4, 6),
)
"""Limbs of the COCO 17-keypoint skeleton (pairs of keypoint indices)."""


_COLOURS = {
    "person": (1.0, 0.55, 0.0, 1.0), "table": (0.55, 0.35, 0.2, 0.8),
    "chair": (0.2, 0.45, 0.8, 0.8), "slot": (0.2, 0.8, 0.2, 0.35), "goal": (0.9, 0.1, 0.6, 1.0),
}


def _marker(ns: str, mid: int, mtype: int, frame_id: str, stamp: float, colour: str,
            lifetime: float) -> Marker:
    m = Marker(header=make_header(frame_id, stamp), ns=ns, id=mid, type=mtype, action=Marker.ADD)
    r, g, b, a = _COLOURS[colour]
    m.color = ColorRGBA(r=r, g=g, b=b, a=a)
    m.pose.orientation.w = 1.0
    m.lifetime = sec_to_duration(lifetime)
    return m


def scene_markers(scene: SceneModel, stamp: float, frame_id: str = "map",
                  layout: Layout | None = None, goal: Sequence[float] | np.ndarray | None = None,
                  lifetime: float = 1.0) -> MarkerArray:
    """RViz markers: a DELETEALL, then person skeletons (LINE_LIST), object boxes (CUBE) with id
    labels, layout slots (translucent CUBE + ARROW) and the anticipated goal (ARROW)."""
    out = MarkerArray()
    clear = Marker(header=make_header(frame_id, stamp), action=Marker.DELETEALL)
    out.markers.append(clear)
    for person in scene.persons:
        m = _marker("persons", int(person.track_id) % (2 ** 31), Marker.LINE_LIST, frame_id,
                    stamp, "person", lifetime)
        m.scale.x = 0.04
        kp = np.asarray(person.keypoints, dtype=float)
        for a, b in COCO_SKELETON:
            if a < len(kp) and b < len(kp) and np.all(np.isfinite(kp[[a, b]])):
                m.points.append(Point(x=kp[a, 0], y=kp[a, 1], z=kp[a, 2]))
                m.points.append(Point(x=kp[b, 0], y=kp[b, 1], z=kp[b, 2]))
        if m.points:
            out.markers.append(m)
    for i, obj in enumerate(scene.objects):
        cls = ObjectClass(obj.cls).value
        box = _marker("objects", i, Marker.CUBE, frame_id, stamp, cls, lifetime)
        box.pose = pose2d_to_pose(obj.pose, z=obj.size[2] / 2.0)
        box.scale.x, box.scale.y, box.scale.z = (float(v) for v in obj.size)
        out.markers.append(box)
        label = _marker("object_ids", i, Marker.TEXT_VIEW_FACING, frame_id, stamp, cls, lifetime)
        label.pose = pose2d_to_pose(obj.pose, z=obj.size[2] + 0.2)
        label.scale.z = 0.2
        label.text = obj.object_id
        out.markers.append(label)
    for i, slot in enumerate(layout.slots if layout is not None else []):
        area = _marker("slots", i, Marker.CUBE, frame_id, stamp, "slot", lifetime)
        area.pose = pose2d_to_pose(slot.pose, z=0.01)
        length, width = FURNITURE_SIZE[ObjectClass(slot.cls).value][:2]
        area.scale.x, area.scale.y, area.scale.z = length, width, 0.02
        out.markers.append(area)
        arrow = _marker("slot_axes", i, Marker.ARROW, frame_id, stamp, "slot", lifetime)
        arrow.pose = pose2d_to_pose(slot.pose, z=0.03)
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.5, 0.05, 0.05
        out.markers.append(arrow)
    if goal is not None and np.all(np.isfinite(np.asarray(goal, dtype=float)[:3])):
        arrow = _marker("anticipated_goal", 0, Marker.ARROW, frame_id, stamp, "goal", lifetime)
        arrow.pose = pose2d_to_pose(goal, z=0.05)
        arrow.scale.x, arrow.scale.y, arrow.scale.z = 0.6, 0.08, 0.08
        out.markers.append(arrow)
    return out
