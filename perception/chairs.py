"""Chair pose from an instance mask and depth (paper Sec. III-B; method of Hau et al. adapted).

Method (one named function per step, :func:`chair_pose_from_points` chains them):

1. :func:`chair_point_cloud` - the chair's points from the depth pixels of its mask, in the
   frame's parent frame (``map`` for an external camera, ``base_link`` for the head camera;
   both have z up with z = 0 on the floor).
2. :func:`split_backrest` - points above the seat height (plus a margin) are the backrest, points
   in a band around the seat height are the seat.
3. :func:`fit_backrest_line` - a line fitted (PCA/total least squares) to the backrest's
   horizontal cross-section (its points projected on the ground plane).
4. :func:`chair_facing` - the line's normal pointing away from the backrest toward the seat
   footprint: the chair's facing direction = its yaw (the chair's x-axis points from the
   backrest toward the seat front).
5. The seat centre: laterally the middle of the seat footprint and the backrest line (both
   projected on the line), in depth half the chair's seat depth in front of the backrest.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from anticipate.config import PerceptionConfig
from anticipate.furniture import CHAIR_SIZE
from anticipate.geometry import wrap_angle
from anticipate.perception.detector import Detection
from anticipate.perception.fusion import ObjectObservation
from anticipate.perception.pointcloud import frame_point_cloud
from anticipate.robot.interface import RGBDFrame

__all__ = [
    "ChairDetection",
    "chair_point_cloud",
    "split_backrest",
    "fit_backrest_line",
    "chair_facing",
    "chair_pose_from_points",
    "estimate_chair_pose",
    "detect_chairs",
]

_MIN_BACKREST_POINTS = 15
_BACKREST_HALF_THICKNESS = 0.02
"""Half the backrest's thickness: the seen backrest surface is this far from its mid-plane, m."""


@dataclass
class ChairDetection:
    """A chair estimated from one view.

    Attributes:
        pose: ``(x, y, theta)``; theta is the facing direction (backrest -> seat front).
        confidence: 0..1.
        backrest_centre: ``(3,)`` centre of the backrest line (its mean height as z).
        backrest_direction: ``(2,)`` unit direction of the backrest line.
        backrest_top: Highest backrest height, m.
        n_points: Points in the instance cloud.
        n_backrest: Backrest points.
        camera, object_hint, size: Source and model.
    """

    pose: np.ndarray
    confidence: float
    backrest_centre: np.ndarray
    backrest_direction: np.ndarray
    backrest_top: float
    n_points: int
    n_backrest: int
    camera: str = ""
    object_hint: str | None = None
    size: tuple[float, float, float] = (0.45, 0.45, CHAIR_SIZE[2])

    def to_observation(self, stamp: float) -> ObjectObservation:
        """This estimate as a fusion input; its std grows as the confidence falls."""
        k = 1.0 / max(self.confidence, 0.05)
        return ObjectObservation(cls="chair", pose=self.pose.copy(), confidence=self.confidence,
                                 size=self.size, stamp=stamp, object_hint=self.object_hint,
                                 camera=self.camera, sigma=0.03 * k, sigma_yaw=math.radians(3.0) * k)


def chair_point_cloud(frame: RGBDFrame, mask: np.ndarray, stride: int = 1) -> np.ndarray:
    """``(N, 3)`` chair points from the valid depth inside ``mask`` (in ``frame.frame_id``)."""
    m = np.asarray(mask)
    if m.shape != np.asarray(frame.depth).shape:
        return np.zeros((0, 3))
    return frame_point_cloud(frame, m > 0, stride=stride)


def split_backrest(points: np.ndarray, seat_height: float,
                   margin: float = 0.06) -> tuple[np.ndarray, np.ndarray]:
    """``(backrest, seat)`` points: above ``seat_height + margin``; within ``margin`` of it."""
    p = np.asarray(points, dtype=float).reshape(-1, 3)
    p = p[np.all(np.isfinite(p), axis=1)]
    back = p[p[:, 2] > seat_height + margin]
    seat = p[np.abs(p[:, 2] - seat_height) <= margin]
    return back, seat


def fit_backrest_line(backrest: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """Total-least-squares line through the backrest's ground-plane cross-section.

    Returns:
        ``(centre (2,), direction (2,), extent)`` where ``extent`` is the points' spread along
        the line (end to end), or None with too few points or no dominant direction.
    """
    b = np.asarray(backrest, dtype=float)
    if len(b) < _MIN_BACKREST_POINTS:
        return None
    xy = b[:, :2]
    c = xy.mean(axis=0)
    _, s, vt = np.linalg.svd(xy - c, full_matrices=False)
    if s[0] < 1e-9 or (len(s) > 1 and s[1] / s[0] > 0.7):
        return None  # a blob, not a bar
    d = vt[0]
    t = (xy - c) @ d
    lo, hi = np.percentile(t, [2, 98])
    centre = c + 0.5 * (lo + hi) * d
    return centre, d, float(hi - lo)


def chair_facing(centre: np.ndarray, direction: np.ndarray, seat: np.ndarray,
                 backrest: np.ndarray) -> np.ndarray | None:
    """Unit normal of the backrest line pointing toward the seat (the chair's facing).

    The seat footprint (seat-height points) decides the side; without seat points, the lower
    part of the chair (points below the backrest's mean) does. None if neither is usable.
    """
    n = np.array([-direction[1], direction[0]])
    ref = None
    if len(seat) >= 5:
        ref = np.asarray(seat, float)[:, :2].mean(axis=0)
    if ref is None or abs(float((ref - centre) @ n)) < 0.02:
        return None
    return n if float((ref - centre) @ n) > 0 else -n


def chair_pose_from_points(points: np.ndarray, cfg: PerceptionConfig,
                           size: tuple[float, float, float] | None = None
                           ) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, int, float] | None:
    """Chair pose from its point cloud (steps 2-5 of the module docstring).

    Returns:
        ``(pose, backrest_centre (3,), direction (2,), backrest_top, n_backrest, confidence)``
        or None when the backrest or the seat cannot be found.
    """
    depth = size[0] if size is not None else cfg.chair_depth
    seat_h = cfg.chair_seat_height
    back, seat = split_backrest(points, seat_h)
    line = fit_backrest_line(back)
    if line is None:
        return None
    centre, d, extent = line
    n = chair_facing(centre, d, seat, back)
    if n is None:
        return None
    lateral = 0.0
    if len(seat) >= 5:
        t = (seat[:, :2] - centre) @ d
        lo, hi = np.percentile(t, [2, 98])
        lateral = 0.5 * (0.5 * (lo + hi))  # average of the footprint middle and the line centre
    seat_centre = centre + lateral * d + (0.5 * depth - _BACKREST_HALF_THICKNESS) * n
    yaw = wrap_angle(math.atan2(n[1], n[0]))
    width = size[1] if size is not None else depth
    conf = float(np.clip(min(1.0, extent / max(1e-3, 0.8 * width)) * min(1.0, len(back) / 60.0), 0.0, 1.0))
    top = float(np.percentile(back[:, 2], 98))
    bc = np.array([centre[0], centre[1], float(back[:, 2].mean())])
    return np.array([seat_centre[0], seat_centre[1], yaw]), bc, d, top, len(back), conf


def estimate_chair_pose(mask: np.ndarray, frame: RGBDFrame, cfg: PerceptionConfig,
                        size: tuple[float, float, float] | None = None,
                        object_hint: str | None = None) -> ChairDetection | None:
    """One chair's pose from its instance mask and the depth of one view; None if not found."""
    pts = chair_point_cloud(frame, mask, stride=1)
    if len(pts) < _MIN_BACKREST_POINTS:
        return None
    res = chair_pose_from_points(pts, cfg, size)
    if res is None:
        return None
    pose, bc, d, top, nb, conf = res
    return ChairDetection(pose=pose, confidence=conf, backrest_centre=bc, backrest_direction=d,
                          backrest_top=top, n_points=len(pts), n_backrest=nb,
                          camera=frame.camera, object_hint=object_hint,
                          size=size if size is not None else (cfg.chair_depth, cfg.chair_depth, CHAIR_SIZE[2]))


def detect_chairs(frame: RGBDFrame, detections: list[Detection], cfg: PerceptionConfig,
                  sizes: dict[str, tuple[float, float, float]] | None = None) -> list[ChairDetection]:
    """Every chair estimate of one view (``chair`` detections); bad ones are skipped."""
    out = []
    for det in detections:
        if det.cls != "chair":
            continue
        size = (sizes or {}).get(det.object_hint or "") or (sizes or {}).get(det.cls)
        try:
            est = estimate_chair_pose(det.mask, frame, cfg, size, det.object_hint)
        except (np.linalg.LinAlgError, ValueError):
            est = None
        if est is not None:
            out.append(est)
    return out
