"""The scene model M of the paper (Eqs. 1-3), the layout L and the pickup areas.

Everything here is plain data: perception produces it, control and behaviors consume it, the
backends (PyBullet, ROS 2) publish it. Frames follow REP-103/105: poses are in ``map`` unless a
name says otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from enum import Enum

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import fold_pi, point_in_polygon, polygon_centroid
from anticipate.robot.model import TIAGO

__all__ = [
    "COCO_KEYPOINTS",
    "NUM_KEYPOINTS",
    "ROOT_KEYPOINTS",
    "ObjectClass",
    "Person",
    "RobotModelState",
    "SceneObject",
    "Slot",
    "Layout",
    "Area",
    "StaticMap",
    "SceneModel",
    "person_root",
]

COCO_KEYPOINTS: tuple[str, ...] = (
    "nose", "left_eye", "right_eye", "left_ear", "right_ear",
    "left_shoulder", "right_shoulder", "left_elbow", "right_elbow",
    "left_wrist", "right_wrist", "left_hip", "right_hip",
    "left_knee", "right_knee", "left_ankle", "right_ankle",
)
"""The K = 17 keypoints of a person, in COCO order."""

NUM_KEYPOINTS = len(COCO_KEYPOINTS)

ROOT_KEYPOINTS = (11, 12)
"""The root joint is the hip centre: the mean of the left and right hip keypoints."""


# A StrEnum would make str() and f-strings of a class give its value ("table") instead of
# "ObjectClass.TABLE", which changes the track ids and messages built from it.
class ObjectClass(str, Enum):  # noqa: UP042
    """Semantic classes of movable furniture."""

    TABLE = "table"
    CHAIR = "chair"

    @property
    def yaw_symmetry(self) -> int:
        """Number of yaw angles in one turn that give the same pose (tables: 2, chairs: 1)."""
        return 2 if self is ObjectClass.TABLE else 1


def person_root(keypoints: np.ndarray) -> np.ndarray:
    """Root joint (hip centre) of a ``(K, 3)`` keypoint array; NaN-tolerant."""
    hips = keypoints[list(ROOT_KEYPOINTS)]
    if np.all(np.isfinite(hips)):
        return hips.mean(axis=0)
    finite = keypoints[np.all(np.isfinite(keypoints), axis=1)]
    if len(finite) == 0:
        return np.full(3, np.nan)
    return finite.mean(axis=0)


@dataclass
class Person:
    """A tracked person (paper Eq. 1).

    Attributes:
        track_id: Stable id of the track.
        keypoints: ``(K, 3)`` keypoints in ``map``; a row of NaN is a keypoint not observed.
        velocity: Root joint velocity ``(3,)`` in ``map``.
        stamp: Time of the estimate, seconds on the backend clock.
        velocity_cov: ``(3, 3)`` covariance of the velocity (zeros when unknown).
        position_cov: ``(3, 3)`` covariance of the root position (zeros when unknown).
    """

    track_id: int
    keypoints: np.ndarray
    velocity: np.ndarray
    stamp: float
    velocity_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))
    position_cov: np.ndarray = field(default_factory=lambda: np.zeros((3, 3)))

    @property
    def root(self) -> np.ndarray:
        """Root joint position (hip centre)."""
        return person_root(self.keypoints)

    @property
    def num_valid_keypoints(self) -> int:
        return int(np.all(np.isfinite(self.keypoints), axis=1).sum())


@dataclass
class RobotModelState:
    """The robot as the sensor network sees it (paper Eq. 2).

    Attributes:
        pose: ``(x, y, theta)`` in ``map``.
        velocity: ``(v_x, v_y, omega)`` in ``base_link``.
        stamp: Time of the estimate.
        covariance: ``(3, 3)`` pose covariance.
        footprint_radius: Radius of the base footprint, metres.
    """

    pose: np.ndarray
    velocity: np.ndarray
    stamp: float
    covariance: np.ndarray = field(default_factory=lambda: np.eye(3) * 1e-4)
    footprint_radius: float = TIAGO.footprint_radius


@dataclass
class SceneObject:
    """A piece of movable furniture (paper Eq. 3).

    Attributes:
        object_id: Stable id (``table_1``, ``chair_2``...).
        cls: Semantic class.
        pose: ``(x, y, theta)`` in ``map``; tables keep theta in [0, pi).
        size: ``(length, width, height)`` in metres; length is along the object's x-axis.
        stamp: Time of the estimate.
        covariance: ``(3, 3)`` pose covariance.
        confidence: 0..1, how sure perception is (1 for ground truth).
        mesh: Name or path of the object's mesh (a key the backend understands).
    """

    object_id: str
    cls: ObjectClass
    pose: np.ndarray
    size: tuple[float, float, float]
    stamp: float = 0.0
    covariance: np.ndarray = field(default_factory=lambda: np.eye(3) * 1e-4)
    confidence: float = 1.0
    mesh: str = ""

    def __post_init__(self) -> None:
        self.cls = ObjectClass(self.cls)
        self.pose = np.asarray(self.pose, dtype=float).copy()
        if self.cls is ObjectClass.TABLE:
            self.pose[2] = fold_pi(self.pose[2])


@dataclass(frozen=True)
class Slot:
    """A target pose in the layout L: where an object of ``cls`` must end up."""

    slot_id: str
    cls: ObjectClass
    x: float
    y: float
    theta: float

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])


@dataclass
class Layout:
    """The target layout L: slots still to fill. A filled slot is removed (paper Sec. III-D)."""

    slots: list[Slot] = field(default_factory=list)

    def of_class(self, cls: ObjectClass | str) -> list[Slot]:
        cls = ObjectClass(cls)
        return [s for s in self.slots if s.cls is cls]

    def remove(self, slot_id: str) -> Slot:
        for i, s in enumerate(self.slots):
            if s.slot_id == slot_id:
                return self.slots.pop(i)
        raise KeyError(f"no slot {slot_id!r} in the layout")

    def get(self, slot_id: str) -> Slot:
        for s in self.slots:
            if s.slot_id == slot_id:
                return s
        raise KeyError(f"no slot {slot_id!r} in the layout")

    def copy(self) -> Layout:
        return Layout(list(self.slots))

    def __len__(self) -> int:
        return len(self.slots)


@dataclass(frozen=True)
class Area:
    """A named polygonal area on the ground, e.g. the table pickup area A_pick^table."""

    name: str
    polygon: tuple[tuple[float, float], ...]

    @property
    def vertices(self) -> np.ndarray:
        return np.asarray(self.polygon, dtype=float)

    @property
    def centre(self) -> np.ndarray:
        """Area centroid of the polygon (computed once: the area is immutable; a copy)."""
        cached = self.__dict__.get("_centre")
        if cached is None:
            cached = polygon_centroid(self.vertices)
            object.__setattr__(self, "_centre", cached)
        return cached.copy()

    def contains(self, point: ArrayLike) -> bool:
        return point_in_polygon(point, self.vertices)


@dataclass
class StaticMap:
    """Occupancy of walls and fixed obstacles on a 2D grid in ``map``.

    Attributes:
        occupancy: ``(H, W)`` bool array, ``True`` where occupied; row i is y, column j is x.
        resolution: Metres per cell.
        origin: ``(x, y)`` of the corner of cell (0, 0) in ``map``.
    """

    occupancy: np.ndarray
    resolution: float
    origin: tuple[float, float]

    def world_to_cell(self, xy) -> np.ndarray:
        """Integer ``(..., 2)`` (row, col) of world points; may lie outside the grid."""
        p = np.asarray(xy, dtype=float)
        col = np.floor((p[..., 0] - self.origin[0]) / self.resolution).astype(int)
        row = np.floor((p[..., 1] - self.origin[1]) / self.resolution).astype(int)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc) -> np.ndarray:
        """Centres ``(..., 2)`` (x, y) of cells given as (row, col)."""
        rc = np.asarray(rc, dtype=float)
        x = self.origin[0] + (rc[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def is_occupied(self, xy) -> bool:
        """True if the point is on an occupied cell or off the map."""
        r, c = self.world_to_cell(np.asarray(xy, dtype=float)[:2])
        h, w = self.occupancy.shape
        if not (0 <= r < h and 0 <= c < w):
            return True
        return bool(self.occupancy[r, c])

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of the grid."""
        h, w = self.occupancy.shape
        return (self.origin[0], self.origin[0] + w * self.resolution,
                self.origin[1], self.origin[1] + h * self.resolution)


@dataclass
class SceneModel:
    """The allocentric semantic scene model M: persons, the robot, objects, with a stamp.

    ``layout`` and ``areas`` are the task context the sensor network's backend holds beside M.
    """

    stamp: float
    persons: list[Person] = field(default_factory=list)
    robot: RobotModelState | None = None
    objects: list[SceneObject] = field(default_factory=list)

    def objects_of_class(self, cls: ObjectClass | str) -> list[SceneObject]:
        cls = ObjectClass(cls)
        return [o for o in self.objects if o.cls is cls]

    def object(self, object_id: str) -> SceneObject | None:
        for o in self.objects:
            if o.object_id == object_id:
                return o
        return None

    def with_objects(self, objects: list[SceneObject]) -> SceneModel:
        return replace(self, objects=objects)
