"""What an external camera sees: the geometry behind render decisions and camera placement.

Pure (numpy and OpenCV's convex-polygon routines, no simulator): the simulated cameras
(:class:`~anticipate.sim.cameras.ExternalCamera`), the render-scheduling policy
(:mod:`anticipate.sim.render_scheduling`), the object pipeline
(:mod:`anticipate.sim.object_pipeline`) and the scenario generator's camera placement
(:mod:`anticipate.app.scenario_generator.coverage`) ask it

* where a camera looks (:func:`look_at_pose`; :func:`camera_model` the camera of a scenario's
  :class:`~anticipate.scenario_specs.CameraSpec`, with the clipping planes
  :data:`CAMERA_NEAR`, :data:`CAMERA_FAR` of the simulated ones);
* whether a camera sees points or an object (:func:`points_in_view`, :func:`sees_point`,
  :func:`sees`): in its image, between its clipping planes;
* how many pixels an object would cover in a view (:func:`expected_area`): the convex hull of its
  projected box, within the image or within a window of it;
* which window of an image can hold some objects (:func:`view_window`), and the intrinsics and
  pixel window of that image rendered at a scale (:func:`scaled_image`);
* at which scale a motion view renders (:func:`view_scale`, :func:`motion_render_scale`);
* how far a point is from an object's footprint (:func:`footprint_distance`).

A camera is anything with the attributes of :class:`CameraModel` (the simulator's
:class:`~anticipate.sim.cameras.ExternalCamera`); an object anything with those of
:class:`Footprint` (a track of the object tracker, or where its movers put it). Windows are
``(u0, v0, u1, v1)`` in full-resolution pixels, ``u1`` and ``v1`` exclusive.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import cv2
import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import rectangle_corners
from anticipate.perception.pointcloud import project_points
from anticipate.robot.interface import CameraIntrinsics
from anticipate.scenario_specs import CameraSpec

__all__ = [
    "Window",
    "CAMERA_NEAR",
    "CAMERA_FAR",
    "CameraModel",
    "PinholeCamera",
    "Footprint",
    "MIN_OBJECT_AREA_PX",
    "MIN_MOTION_AREA_PX",
    "MOTION_SCALE_STEP",
    "WINDOW_MARGIN",
    "WINDOW_HEIGHT_MARGIN",
    "WINDOW_PAD_PX",
    "WINDOW_MAX_FRACTION",
    "DEFAULT_HEIGHT",
    "look_at_pose",
    "camera_model",
    "points_in_view",
    "sees_point",
    "sees",
    "expected_area",
    "view_window",
    "view_scale",
    "motion_render_scale",
    "scaled_image",
    "footprint_distance",
]

Window = tuple[int, int, int, int]
"""A pixel window ``(u0, v0, u1, v1)`` of an image: columns ``u0..u1-1``, rows ``v0..v1-1``."""

MIN_OBJECT_AREA_PX = 1500.0
"""An object view counts (for re-rendering and for missed detections) when the object's box
covers at least this many pixels at the render's resolution."""

MIN_MOTION_AREA_PX = 1500.0
"""A motion view renders at ``object_motion_render_scale`` when the object covers at least this
many pixels there, else larger (a smaller image of a table biases its pose)."""

MOTION_SCALE_STEP = 0.125
"""Render scales of table motion views that are too small at ``object_motion_render_scale`` are
rounded up to multiples of this (a few distinct image sizes)."""

WINDOW_MARGIN = 0.4
"""A view rendered for some objects only covers the window of the image in which they can be:
their boxes grown by this much on the ground (what a carried object moves between two object
updates, or a pushed chair ahead of its lagging track), m."""

WINDOW_HEIGHT_MARGIN = 0.3
"""... and this much upward (a table lifted by its carriers), m."""

WINDOW_PAD_PX = 8
"""... and the projected window padded by this many pixels on each side."""

WINDOW_MAX_FRACTION = 0.6
"""A window larger than this fraction of the image is rendered as the whole image."""

DEFAULT_HEIGHT = 0.5
"""Height of an object whose size gives none, m."""

CAMERA_NEAR = 0.1
"""Near clipping plane of an external camera, m."""

CAMERA_FAR = 30.0
"""Far clipping plane of an external camera (its range), m."""


class CameraModel(Protocol):
    """A fixed pinhole camera (the attributes of :class:`~anticipate.sim.cameras.ExternalCamera`).

    Attributes:
        name: Camera name.
        intrinsics: Full-resolution pinhole intrinsics.
        pose: 4x4 optical-frame pose in ``map`` (z forward, x right, y down).
        position: ``(3,)`` optical centre in ``map``.
        fov: Vertical field of view, degrees.
        near: Near clipping plane, m.
        far: Far clipping plane, m.
    """

    name: str
    intrinsics: CameraIntrinsics
    pose: np.ndarray
    position: np.ndarray
    fov: float
    near: float
    far: float


@dataclass
class PinholeCamera:
    """A fixed pinhole camera without a renderer (a :class:`CameraModel`): what
    :func:`camera_model` makes of a scenario's camera."""

    name: str
    intrinsics: CameraIntrinsics
    pose: np.ndarray
    position: np.ndarray
    fov: float
    near: float = CAMERA_NEAR
    far: float = CAMERA_FAR


def look_at_pose(position: ArrayLike, target: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> np.ndarray:
    """The 4x4 optical-frame pose of a camera at ``position`` looking at ``target``.

    z points at the target, x to the image's right (horizontal when looking forward), y down.
    """
    pos = np.asarray(position, dtype=float)
    z = np.asarray(target, dtype=float) - pos
    z /= np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, dtype=float))
    if np.linalg.norm(x) < 1e-6:  # looking straight down or up: pick any horizontal x
        x = np.cross(z, np.array([0.0, 1.0, 0.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, pos
    return T


def camera_model(spec: CameraSpec) -> PinholeCamera:
    """The camera a scenario's ``cameras`` entry describes, as the simulator builds it."""
    return PinholeCamera(spec.name, CameraIntrinsics.from_fov(int(spec.width), int(spec.height), float(spec.fov)),
                         look_at_pose(spec.position, spec.look_at), np.asarray(spec.position, dtype=float),
                         float(spec.fov))


class Footprint(Protocol):
    """An object's box: pose ``(x, y, theta)`` on the floor, ``size`` ``(length, width[, height])``
    and class name."""

    @property
    def pose(self) -> np.ndarray: ...

    @property
    def size(self) -> tuple[float, ...]: ...

    @property
    def cls(self) -> str: ...


def _height(size: tuple[float, ...]) -> float:
    return size[2] if len(size) > 2 else DEFAULT_HEIGHT


def points_in_view(cam: CameraModel, points: ArrayLike) -> np.ndarray:
    """``(N,)`` bool: which of the ``(N, 3)`` points project into ``cam``'s image between its
    clipping planes (occlusion aside)."""
    uv, d = project_points(np.asarray(points, float).reshape(-1, 3), cam.intrinsics, cam.pose)
    with np.errstate(invalid="ignore"):
        return (np.isfinite(uv[:, 0]) & (d > cam.near) & (d < cam.far)
                & (uv[:, 0] >= 0) & (uv[:, 0] < cam.intrinsics.width)
                & (uv[:, 1] >= 0) & (uv[:, 1] < cam.intrinsics.height))


def sees_point(cam: CameraModel, point: np.ndarray) -> bool:
    """Whether ``point`` ``(3,)`` projects into ``cam``'s image between its clipping planes."""
    return bool(points_in_view(cam, np.asarray(point, float)[:3])[0])


def sees(cam: CameraModel, obj: Footprint) -> bool:
    """Whether ``cam`` sees the centre of ``obj``'s top."""
    x, y = obj.pose[:2]
    return sees_point(cam, np.array([x, y, _height(obj.size)]))


def expected_area(cam: CameraModel, obj: Footprint, top_thickness: float, scale: float = 1.0,
                  window: Window | None = None) -> float:
    """Pixels ``obj`` would cover in ``cam`` rendered at ``scale`` (0 if unseen).

    The convex hull of its projected box - a table's tabletop slab (``top_thickness`` thick), a
    chair's whole box (its top face alone would badly underrate the backrest and seat a camera
    sees) - within the image, or within ``window`` (full-resolution pixels) of it.
    """
    if not sees(cam, obj):
        return 0.0
    L, W = obj.size[0], obj.size[1]
    H = _height(obj.size)
    z0 = max(0.0, H - top_thickness) if obj.cls == "table" else 0.0
    corners = rectangle_corners(obj.pose, L, W)
    box = np.vstack([np.column_stack([corners, np.full(4, H)]),
                     np.column_stack([corners, np.full(4, z0)])])
    uv, d = project_points(box, cam.intrinsics, cam.pose)
    if not np.all(np.isfinite(uv)) or np.any(d <= cam.near):
        return 0.0
    hull = cv2.convexHull(uv.astype(np.float32))
    u0, v0, u1, v1 = window or (0, 0, cam.intrinsics.width, cam.intrinsics.height)
    image = np.array([[u0, v0], [u1, v0], [u1, v1], [u0, v1]], np.float32).reshape(-1, 1, 2)
    area, _ = cv2.intersectConvexConvex(hull, image)  # the part inside the image
    return float(area) * scale * scale


def view_window(cam: CameraModel, regions: Sequence[Footprint]) -> Window | None:
    """The window of ``cam``'s image in which the objects of ``regions`` can be.

    Their boxes grown by :data:`WINDOW_MARGIN` on the ground and :data:`WINDOW_HEIGHT_MARGIN`
    upward, projected, padded by :data:`WINDOW_PAD_PX`. None (the whole image) without regions,
    for a box reaching behind the camera, or for a window larger than
    :data:`WINDOW_MAX_FRACTION` of the image.
    """
    if not regions:
        return None
    boxes = []
    for r in regions:
        corners = rectangle_corners(r.pose, r.size[0] + 2.0 * WINDOW_MARGIN,
                                    r.size[1] + 2.0 * WINDOW_MARGIN)
        top = _height(r.size) + WINDOW_HEIGHT_MARGIN
        boxes += [np.column_stack([corners, np.full(4, top)]),
                  np.column_stack([corners, np.zeros(4)])]
    uv, d = project_points(np.vstack(boxes), cam.intrinsics, cam.pose)
    if not np.all(np.isfinite(uv)) or np.any(d <= cam.near):
        return None
    w, h = cam.intrinsics.width, cam.intrinsics.height
    u0 = max(0, int(math.floor(uv[:, 0].min())) - WINDOW_PAD_PX)
    v0 = max(0, int(math.floor(uv[:, 1].min())) - WINDOW_PAD_PX)
    u1 = min(w, int(math.ceil(uv[:, 0].max())) + 1 + WINDOW_PAD_PX)
    v1 = min(h, int(math.ceil(uv[:, 1].max())) + 1 + WINDOW_PAD_PX)
    if u1 - u0 < 2 or v1 - v0 < 2 or (u1 - u0) * (v1 - v0) > WINDOW_MAX_FRACTION * w * h:
        return None
    return u0, v0, u1, v1


def view_scale(cam: CameraModel, obj: Footprint, scale: float, top_thickness: float) -> tuple[float, float]:
    """``(render scale, expected area at it)`` of a motion view of ``obj`` at motion scale ``scale``.

    The motion scale when the object covers :data:`MIN_MOTION_AREA_PX` there; else, for a table,
    the smallest scale on a grid of :data:`MOTION_SCALE_STEP` at which it still does (a far table;
    the image costs in proportion to its pixels), for a chair full resolution (a small object's
    pose from a coarse mask is biased); ``(0, 0)`` when even full resolution shows less than
    :data:`MIN_OBJECT_AREA_PX`.
    """
    full_area = expected_area(cam, obj, top_thickness)
    if full_area * scale * scale >= MIN_MOTION_AREA_PX:
        return scale, full_area * scale * scale
    if full_area >= MIN_OBJECT_AREA_PX:
        if obj.cls != "table":
            return 1.0, full_area
        needed = math.sqrt(MIN_MOTION_AREA_PX / full_area)
        s = min(1.0, math.ceil(needed / MOTION_SCALE_STEP - 1e-9) * MOTION_SCALE_STEP)
        return s, full_area * s * s
    return 0.0, 0.0


def motion_render_scale(cam: CameraModel, scale: float, window: Window | None) -> float:
    """A motion view's scale: full resolution when its ``window`` has no more pixels than the
    whole image at ``scale`` (as cheap, and sharper), else ``scale``."""
    if window is not None:
        i = cam.intrinsics
        if (window[2] - window[0]) * (window[3] - window[1]) <= scale * scale * i.width * i.height:
            return 1.0
    return scale


def scaled_image(cam: CameraModel, scale: float,
                 window: Window | None) -> tuple[CameraIntrinsics, Window | None]:
    """The intrinsics of ``cam``'s image at ``scale`` (``cam.intrinsics`` itself at full
    resolution) and ``window`` (full-resolution pixels) in that image's pixels (None: the
    whole image)."""
    i = cam.intrinsics
    if scale < 0.999:
        i = CameraIntrinsics.from_fov(max(16, int(round(i.width * scale))),
                                      max(12, int(round(i.height * scale))), cam.fov)
    if window is None:
        return i, None
    sx, sy = i.width / cam.intrinsics.width, i.height / cam.intrinsics.height
    u0, v0 = int(math.floor(window[0] * sx)), int(math.floor(window[1] * sy))
    u1 = min(i.width, int(math.ceil(window[2] * sx)))
    v1 = min(i.height, int(math.ceil(window[3] * sy)))
    return i, (u0, v0, u1, v1)


def footprint_distance(obj: Footprint, xy: np.ndarray) -> float:
    """Distance of ``xy`` to ``obj``'s footprint rectangle (0 inside), m."""
    c, s = math.cos(obj.pose[2]), math.sin(obj.pose[2])
    dx, dy = xy[0] - obj.pose[0], xy[1] - obj.pose[1]
    lx, ly = c * dx + s * dy, -s * dx + c * dy
    ex = max(abs(lx) - 0.5 * obj.size[0], 0.0)
    ey = max(abs(ly) - 0.5 * obj.size[1], 0.0)
    return math.hypot(ex, ey)
