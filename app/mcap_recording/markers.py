"""The scene of a run as one ``visualization_msgs/MarkerArray`` for ``run.mcap`` (pure).

Every array is the whole scene at its instant, in ``map``: a ``DELETEALL``, then by namespace

- ``walls``: a ``CUBE`` per wall of the scenario (its box);
- ``furniture``: a ``CUBE`` per object of the scene model (the estimate; ``text`` its id);
- ``furniture_truth``: a translucent ``CUBE`` per object where the simulator has it (simulation
  only; ``text`` its id);
- ``slots``: a flat ``CUBE`` per layout slot, the class's nominal footprint
  (:data:`~anticipate.furniture.FURNITURE_SIZE`; ``text`` the slot's id);
- ``predicted_persons``: a ``SPHERE_LIST`` per tracked person and prediction offset ``dt`` of
  Alg. 1 (:func:`~anticipate.control.anticipation.prediction_steps`, 0 .. ``t_pred``): the
  person's finite keypoints moved by ``dt`` times its root velocity (lines 5-8 of Alg. 1, here in
  ``map``), fading with ``dt``; ``id`` = ``track_id * 64 + step``;
- ``cameras``: a ``LINE_LIST`` per external camera, its frustum out to :data:`FRUSTUM_DEPTH`
  (``text`` the camera's name).

Markers never expire (``lifetime`` 0): the next array's ``DELETEALL`` replaces them.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from visualization_msgs.msg import Marker

from anticipate.app.mcap_recording.convert import header, to_plain
from anticipate.furniture import FURNITURE_SIZE
from anticipate.robot.interface import CameraIntrinsics
from anticipate.robot.ros2.messages import pose2d_to_pose
from anticipate.scenario_specs import WallSpec
from anticipate.scene import ObjectClass, Person, SceneObject, Slot
from anticipate.se3 import Matrix

__all__ = ["FRUSTUM_DEPTH", "NAMESPACES", "CameraView", "predicted_keypoints", "frustum_segments",
           "scene_markers"]

FRUSTUM_DEPTH = 2.0
"""How far a camera's frustum is drawn along its optical axis, m."""

NAMESPACES = ("walls", "furniture", "furniture_truth", "slots", "predicted_persons", "cameras")
"""The marker namespaces, in the order of an array."""

_ADD, _DELETEALL = Marker.ADD, Marker.DELETEALL
_CUBE, _SPHERE_LIST, _LINE_LIST = Marker.CUBE, Marker.SPHERE_LIST, Marker.LINE_LIST
_COLOURS = {"wall": (0.45, 0.45, 0.45, 1.0), "table": (0.55, 0.35, 0.2, 0.85), "chair": (0.2, 0.45, 0.8, 0.85),
            "truth": (0.1, 0.1, 0.1, 0.3), "slot": (0.2, 0.8, 0.2, 0.35), "person": (1.0, 0.55, 0.0, 1.0),
            "camera": (0.1, 0.1, 0.8, 1.0)}


@dataclass(frozen=True)
class CameraView:
    """An external camera: ``pose`` the ``(4, 4)`` optical frame (z forward, x right, y down) in
    ``map``."""

    name: str
    pose: Matrix
    intrinsics: CameraIntrinsics


def predicted_keypoints(person: Person, steps: np.ndarray) -> np.ndarray:
    """``(S, K', 3)``: the person's finite keypoints moved by ``dt * velocity`` for each ``dt``
    of ``steps`` (only ``dt = 0`` when the velocity is not finite)."""
    kp = np.asarray(person.keypoints, dtype=float).reshape(-1, 3)
    kp = kp[np.all(np.isfinite(kp), axis=1)]
    vel = np.asarray(person.velocity, dtype=float).reshape(3)
    dts = np.asarray(steps, dtype=float) if np.all(np.isfinite(vel)) else np.zeros(1)
    return kp[None, :, :] + dts[:, None, None] * vel[None, None, :]


def frustum_segments(camera: CameraView, depth: float = FRUSTUM_DEPTH) -> np.ndarray:
    """``(16, 3)`` ends of the frustum's 8 segments in ``map``: centre to each image corner at
    ``depth``, then the rectangle of the corners."""
    k = camera.intrinsics
    corners_px = np.array([[0.0, 0.0], [k.width, 0.0], [k.width, k.height], [0.0, k.height]])
    rays = np.stack([(corners_px[:, 0] - k.cx) / k.fx, (corners_px[:, 1] - k.cy) / k.fy,
                     np.ones(4)], axis=1) * depth
    pose = np.asarray(camera.pose, dtype=float)
    corners = rays @ pose[:3, :3].T + pose[:3, 3]
    centre = pose[:3, 3]
    segments = [p for c in corners for p in (centre, c)]
    segments += [p for i in range(4) for p in (corners[i], corners[(i + 1) % 4])]
    return np.asarray(segments)


_IDENTITY = {"position": {"x": 0.0, "y": 0.0, "z": 0.0}, "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}


def _marker(ns: str, mid: int, mtype: int, head: dict, colour: tuple[float, float, float, float], *,
            pose: dict = _IDENTITY, scale: Sequence[float] = (1.0, 1.0, 1.0), points: np.ndarray | None = None,
            text: str = "") -> dict:
    """A ``Marker`` dict (the fields not given keep their defaults: ``lifetime`` 0, ...)."""
    return {"header": head, "ns": ns, "id": int(mid) % (2 ** 31), "type": mtype, "action": _ADD, "pose": pose,
            "scale": {"x": float(scale[0]), "y": float(scale[1]), "z": float(scale[2])},
            "color": {"r": colour[0], "g": colour[1], "b": colour[2], "a": colour[3]},
            "points": [] if points is None else [{"x": x, "y": y, "z": z} for x, y, z in
                                                 np.asarray(points, dtype=float).reshape(-1, 3).tolist()],
            "text": text}


def _box(ns: str, mid: int, head: dict, pose: Sequence[float] | np.ndarray, size: Sequence[float], z: float,
         colour: tuple[float, float, float, float], text: str = "") -> dict:
    return _marker(ns, mid, _CUBE, head, colour, pose=to_plain(pose2d_to_pose(pose, z=z)), scale=size, text=text)


def _objects(ns: str, objects: Sequence[SceneObject], head: dict, truth: bool) -> list[dict]:
    out = []
    for i, obj in enumerate(sorted(objects, key=lambda o: o.object_id)):
        colour = _COLOURS["truth"] if truth else _COLOURS[ObjectClass(obj.cls).value]
        out.append(_box(ns, i, head, obj.pose, obj.size, 0.5 * obj.size[2], colour, obj.object_id))
    return out


def scene_markers(t: float, *, walls: Sequence[WallSpec] = (), objects: Sequence[SceneObject] = (),
                  truth: Sequence[SceneObject] | None = None, slots: Sequence[Slot] = (),
                  persons: Sequence[Person] = (), steps: np.ndarray | None = None,
                  cameras: Sequence[CameraView] = ()) -> dict:
    """The scene at ``t`` as a ``MarkerArray`` dict (see the module).

    Args:
        t: Stamp, s.
        walls: The scenario's walls.
        objects: The scene model's objects (the estimate).
        truth: The objects where the simulator has them (None: no ``furniture_truth``).
        slots: The layout's slots.
        persons: The tracked persons.
        steps: The prediction offsets, s (None: ``dt = 0`` only).
        cameras: The external cameras.
    """
    head = header("map", t)
    markers: list[dict] = [{"header": head, "action": _DELETEALL}]
    for i, wall in enumerate(walls):
        markers.append(_box("walls", i, head, wall.pose, (wall.length + wall.thickness, wall.thickness, wall.height),
                            0.5 * wall.height, _COLOURS["wall"]))
    markers += _objects("furniture", objects, head, truth=False)
    if truth is not None:
        markers += _objects("furniture_truth", truth, head, truth=True)
    for i, slot in enumerate(slots):
        length, width = FURNITURE_SIZE[ObjectClass(slot.cls).value][:2]
        markers.append(_box("slots", i, head, slot.pose, (length, width, 0.02), 0.01, _COLOURS["slot"], slot.slot_id))
    dts = np.zeros(1) if steps is None else np.asarray(steps, dtype=float)
    t_max = float(dts.max()) if len(dts) and dts.max() > 0 else 1.0
    r, g, b, a = _COLOURS["person"]
    for person in persons:
        for k, points in enumerate(predicted_keypoints(person, dts)):
            if len(points):
                fade = 1.0 - 0.8 * (dts[k] / t_max if k < len(dts) else 0.0)
                markers.append(_marker("predicted_persons", int(person.track_id) * 64 + k, _SPHERE_LIST, head,
                                       (r, g, b, a * fade), scale=(0.06, 0.06, 0.06), points=points))
    for i, camera in enumerate(cameras):
        markers.append(_marker("cameras", i, _LINE_LIST, head, _COLOURS["camera"], scale=(0.02, 0.02, 0.02),
                               points=frustum_segments(camera), text=camera.name))
    return {"markers": markers}
