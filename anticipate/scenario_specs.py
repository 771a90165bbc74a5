"""The specs of a simulated run: the room, cameras, robot, furniture, slots, people and the run.

Plain frozen dataclasses. Those read from a scenario file (:mod:`anticipate.scenario`) carry the
bounds of every field (:mod:`anticipate.validation`); the bounds below are generous for a room of
a lab or a home and keep what a file could ask for finite (coordinates within
:data:`COORDINATE_LIMIT`, counts of cameras, furniture, slots, people and waypoints, image sizes).
Units are metres, radians (poses) and degrees (a camera's field of view only).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from anticipate.cocarrier_params import CoCarrierParams, preset_for
from anticipate.config import MAX_IMAGE_PIXELS, MAX_IMAGE_SIDE, MIN_IMAGE_SIDE
from anticipate.furniture import FURNITURE_MASS, FURNITURE_SIZE
from anticipate.geometry import rectangle_corners
from anticipate.robot.model import ROBOT_MODELS
from anticipate.scene import Area, Layout, ObjectClass, Slot, StaticMap
from anticipate.validation import REQUIRED, Invalid, Rule, bounded, choice, nested, renamed, ruled, sequence, vector

__all__ = [
    "COORDINATE_LIMIT",
    "MAX_SEED",
    "MAX_CAMERAS",
    "MAX_WAYPOINTS",
    "PERSON_RADIUS",
    "PERSON_SPEED_RANGE",
    "PERSON_ROLES",
    "AREA_NAMES",
    "DEFAULT_WALL_THICKNESS",
    "DEFAULT_WALL_HEIGHT",
    "POSE",
    "WallSpec",
    "CameraSpec",
    "RobotSpec",
    "FurnitureSpec",
    "SlotSpec",
    "WaypointSpec",
    "PersonSpec",
    "GENERATED_SHAPES",
    "GENERATED_ARRANGEMENTS",
    "UNREACHABLE_KINDS",
    "UnreachableSpec",
    "GeneratorSpec",
    "Scenario",
]

COORDINATE_LIMIT = 50.0
"""Every coordinate (and pose angle) of a scenario lies within +-this, m (rad)."""

MAX_SEED = 2**32 - 1
"""Largest random seed (of a file's ``seed``, a generator's seed and a command's ``--seed``)."""

MAX_CAMERAS = 32
"""Most external cameras of a scenario."""

MAX_WAYPOINTS = 500
"""Most waypoints of one scripted person."""

PERSON_RADIUS = 0.25
"""Body radius of a person (starts are checked against walls, furniture and the robot), m."""

PERSON_SPEED_RANGE = (0.8, 2.5)
"""Speeds a scripted person may walk (or run) at, m/s."""

PERSON_ROLES: tuple[str, ...] = ("scripted", "co-carrier")
"""``scripted``: walks its waypoints; ``co-carrier``: driven by the co-carrier's policy."""

AREA_NAMES: tuple[str, ...] = ("table_pickup", "chair_pickup", "layout")
"""The areas a scenario may name."""

DEFAULT_WALL_THICKNESS = 0.2
"""Thickness of a wall a scenario gives none, m."""

DEFAULT_WALL_HEIGHT = 2.2
"""Height of a wall a scenario gives none, m."""

POSE = "numbers [x, y, theta]"
_POINT = "numbers [x, y]"
_POINT3 = "numbers [x, y, z]"
_C = COORDINATE_LIMIT


@dataclass(frozen=True)
class WallSpec:
    """A straight wall: a box of ``thickness`` x ``height`` centred on the segment start-end.

    Attributes:
        start: ``(x, y)`` of one end of the centre line.
        end: ``(x, y)`` of the other end.
        thickness: Wall thickness, m.
        height: Wall height, m.
        occluder: True for interior walls listed under ``room.occluders``.
    """

    start: tuple[float, float]
    end: tuple[float, float]
    thickness: float = DEFAULT_WALL_THICKNESS
    height: float = DEFAULT_WALL_HEIGHT
    occluder: bool = False

    @property
    def length(self) -> float:
        return math.hypot(self.end[0] - self.start[0], self.end[1] - self.start[1])

    @property
    def pose(self) -> np.ndarray:
        """``(x, y, theta)`` of the wall's centre, x along the wall."""
        cx = 0.5 * (self.start[0] + self.end[0])
        cy = 0.5 * (self.start[1] + self.end[1])
        th = math.atan2(self.end[1] - self.start[1], self.end[0] - self.start[0])
        return np.array([cx, cy, th])

    def corners(self) -> np.ndarray:
        """``(4, 2)`` footprint of the wall box; the ends extend by half the thickness so that
        walls meeting at a corner close it."""
        return rectangle_corners(self.pose, self.length + self.thickness, self.thickness)


@dataclass(frozen=True)
class CameraSpec:
    """An external RGB-D camera of the sensor network.

    Attributes:
        name: Unique name.
        position: ``(x, y, z)`` of the optical centre in ``map``.
        look_at: ``(x, y, z)`` the optical axis passes through.
        fov: Vertical field of view, degrees.
        width: Image width, pixels.
        height: Image height, pixels (at most :data:`~anticipate.config.MAX_IMAGE_PIXELS` in all).
    """

    name: str
    position: tuple[float, float, float] = vector(REQUIRED, -_C, _C, what=_POINT3, unit="m")
    look_at: tuple[float, float, float] = vector(REQUIRED, -_C, _C, what=_POINT3, unit="m")
    fov: float = bounded(60.0, 5.0, 170.0, unit="deg")
    width: int = bounded(640, MIN_IMAGE_SIDE, MAX_IMAGE_SIDE, unit="px")
    height: int = bounded(480, MIN_IMAGE_SIDE, MAX_IMAGE_SIDE, unit="px")

    def validate(self) -> None:
        """Checks across fields: a viewing direction, an image of at most the largest size."""
        if np.linalg.norm(np.subtract(self.look_at, self.position)) < 1e-3:
            raise Invalid("look_at", "must differ from the camera position")
        if self.width * self.height > MAX_IMAGE_PIXELS:
            raise Invalid("width", f"an image of {self.width} x {self.height} pixels has more "
                                   f"than {MAX_IMAGE_PIXELS} pixels")


@dataclass(frozen=True, kw_only=True)
class RobotSpec:
    """Which robot and where it starts.

    Attributes:
        model: A name of :data:`anticipate.robot.model.ROBOT_MODELS`.
        start: ``(x, y, theta)`` at t = 0.
        goal: Optional ``(x, y, theta)`` a navigation run drives to (the ``corner`` scenario).
    """

    model: str = choice("tiago", ROBOT_MODELS)
    start: tuple[float, float, float] = vector(REQUIRED, -_C, _C, what=POSE)
    goal: tuple[float, float, float] | None = vector(None, -_C, _C, what=POSE)

    @property
    def radius(self) -> float:
        """Footprint radius of the model, m."""
        return ROBOT_MODELS[self.model].footprint_radius


@dataclass(frozen=True)
class FurnitureSpec:
    """A piece of furniture at its initial pose.

    Attributes:
        object_id: Unique id (``table_1``...); ``id`` in a file.
        cls: ``table`` or ``chair``; ``class`` in a file.
        pose: ``(x, y, theta)`` in ``map``; for a chair x points the way a seated person faces
            (the backrest is on its -x side).
        size: ``(length, width, height)``, m; length along the object's x-axis (default: the
            class's, :data:`anticipate.furniture.FURNITURE_SIZE`).
    """

    object_id: str = renamed(REQUIRED, "id")
    cls: str = choice(REQUIRED, FURNITURE_SIZE, key="class")
    pose: tuple[float, float, float] = vector(REQUIRED, -_C, _C, what=POSE)
    size: tuple[float, float, float] = ruled(REQUIRED, Rule(
        low=0.05, high=10.0, unit="m", what="numbers [length, width, height]",
        fallback=lambda values: FURNITURE_SIZE[values["cls"]]))

    @property
    def mass(self) -> float:
        return FURNITURE_MASS[self.cls]

    def corners(self) -> np.ndarray:
        return rectangle_corners(self.pose, self.size[0], self.size[1])


@dataclass(frozen=True)
class SlotSpec:
    """A layout slot: where an object of class ``cls`` must end up (``pose`` in ``map``).

    Attributes:
        slot_id: Unique id; ``id`` in a file.
        cls: ``table`` or ``chair``; ``class`` in a file.
        pose: ``(x, y, theta)`` of the object's centre in the slot.
    """

    slot_id: str = renamed(REQUIRED, "id")
    cls: str = choice(REQUIRED, FURNITURE_SIZE, key="class")
    pose: tuple[float, float, float] = vector(REQUIRED, -_C, _C, what=POSE)

    def to_slot(self) -> Slot:
        return Slot(self.slot_id, ObjectClass(self.cls), *self.pose)


@dataclass(frozen=True)
class WaypointSpec:
    """One waypoint of a scripted person: walk to ``xy`` at ``speed`` (m/s), then wait ``wait_s``."""

    xy: tuple[float, float] = vector(REQUIRED, -_C, _C, what=_POINT, unit="m")
    speed: float = bounded(1.2, *PERSON_SPEED_RANGE, unit="m/s")
    """Speed toward the waypoint, m/s (a walk about 1.2, a run up to 2.5)."""
    wait_s: float = bounded(0.0, 0.0, 3600.0, unit="s")
    stop: bool = True
    """Stop on the waypoint (False: walk on through it toward the next one without stopping)."""

    def validate(self) -> None:
        """A waypoint walked through has no wait."""
        if not self.stop and self.wait_s > 0.0:
            raise Invalid("stop", "a waypoint walked through (stop: false) has no wait_s")


@dataclass(frozen=True)
class PersonSpec:
    """A person in the scene.

    Attributes:
        person_id: Unique id; ``id`` in a file.
        start: ``(x, y, theta)`` where the person stands at t = 0.
        role: ``scripted`` (walks ``waypoints``) or ``co-carrier`` (idle until its policy drives it).
        waypoints: The scripted path, in order.
        start_time: Simulated time the scripted walk begins, s.
        loop: Repeat the waypoints forever (the walk returns to the first waypoint).
        turn_back: At the last waypoint turn back and walk the waypoints in reverse to the first
            and on to where the walk began (with ``loop``: back and forth forever).
        avoid_robot: The person walks round the robot (False: it walks on as if the robot were
            not there, a collision course for the robot to avoid; walls, furniture and people it
            still walks round).
        params: The co-carrier's parameters (a co-carrier only; a file may name a preset with
            ``subject`` and override keys beside it).
    """

    person_id: str = renamed(REQUIRED, "id")
    start: tuple[float, float, float] = vector(REQUIRED, -_C, _C, what=POSE)
    role: str = choice("scripted", PERSON_ROLES)
    waypoints: tuple[WaypointSpec, ...] = sequence((), max_items=MAX_WAYPOINTS, what="waypoints")
    start_time: float = bounded(0.0, 0.0, 86400.0, unit="s")
    loop: bool = False
    turn_back: bool = False
    avoid_robot: bool = True
    params: CoCarrierParams | None = nested(None, base=preset_for)

    def validate(self) -> None:
        """Checks across fields: the waypoints and parameters that the role takes."""
        if self.role == "scripted" and not self.waypoints:
            raise Invalid("waypoints", "a scripted person needs at least one waypoint (or role: co-carrier)")
        if self.role == "co-carrier" and self.waypoints:
            raise Invalid("waypoints", "a co-carrier is driven by its policy: no waypoints")
        if self.params is not None and self.role != "co-carrier":
            raise Invalid("params", "only a co-carrier takes params")
        if self.turn_back and self.role != "scripted":
            raise Invalid("turn_back", "only a scripted person walks its waypoints back")


GENERATED_SHAPES: tuple[str, ...] = ("rect", "L")
"""Room shapes of a generated scenario: a rectangle or an L (a rectangle less one corner)."""

GENERATED_ARRANGEMENTS: tuple[str, ...] = ("rows", "U", "L", "facing", "arbitrary")
"""Slot arrangements of a generated scenario's layout."""

UNREACHABLE_KINDS: tuple[str, ...] = ("walled_slot", "narrow_gap")
"""How a generated scenario makes slots unreachable: low walls round one table slot, or the
layout area behind a gap in a wall narrower than the robot."""


@dataclass(frozen=True)
class UnreachableSpec:
    """``generator.unreachable``: the slots no robot can reach, and why.

    Attributes:
        kind: One of :data:`UNREACHABLE_KINDS`.
        slots: Ids of the slots the robot cannot reach (their robot poses are walled off).
    """

    kind: str = choice(REQUIRED, UNREACHABLE_KINDS)
    slots: tuple[str, ...] = sequence(REQUIRED, min_items=1, max_items=100, what="slot ids")


@dataclass(frozen=True)
class GeneratorSpec:
    """``generator``: how ``anticipate scenario generate`` made the file (metadata; the run
    ignores it, benches and tests read it).

    Attributes:
        seed: The generator's seed.
        shape: Room shape, one of :data:`GENERATED_SHAPES`.
        arrangement: Slot arrangement, one of :data:`GENERATED_ARRANGEMENTS`.
        command: The command line that makes the same file again.
        unreachable: The slots made unreachable on purpose (None: every slot is reachable).
    """

    seed: int = bounded(REQUIRED, 0, MAX_SEED)
    shape: str = choice(REQUIRED, GENERATED_SHAPES)
    arrangement: str = choice(REQUIRED, GENERATED_ARRANGEMENTS)
    command: str | None = None
    unreachable: UnreachableSpec | None = None


@dataclass(frozen=True)
class Scenario:
    """A validated scenario (see ``docs/scenarios.md``).

    Attributes:
        name: Scenario name.
        source: File it was read from ("" for one built from a dict).
        seed: Default random seed of the run.
        time_s: Limit on the simulated duration, s.
        walls: Outer walls and occluders.
        cameras: External cameras.
        robot: Robot model and start.
        furniture: Initial furniture.
        area_polygons: Area name -> polygon vertices.
        slots: The target layout.
        people: People in the scene.
        generator: How the generator made it (None for a file written by hand).
    """

    name: str
    source: str
    seed: int
    time_s: float
    walls: tuple[WallSpec, ...]
    cameras: tuple[CameraSpec, ...]
    robot: RobotSpec
    furniture: tuple[FurnitureSpec, ...]
    area_polygons: Mapping[str, tuple[tuple[float, float], ...]] = field(hash=False)
    slots: tuple[SlotSpec, ...] = ()
    people: tuple[PersonSpec, ...] = ()
    generator: GeneratorSpec | None = None

    def layout(self) -> Layout:
        """A fresh :class:`~anticipate.scene.Layout` of the scenario's slots (safe to mutate)."""
        return Layout([s.to_slot() for s in self.slots])

    def areas(self) -> dict[str, Area]:
        """Area name -> :class:`~anticipate.scene.Area`."""
        return {name: Area(name, poly) for name, poly in self.area_polygons.items()}

    @property
    def occluders(self) -> tuple[WallSpec, ...]:
        return tuple(w for w in self.walls if w.occluder)

    def furniture_by_id(self, object_id: str) -> FurnitureSpec:
        return self._find(self.furniture, "object_id", object_id, "furniture")

    def person(self, person_id: str) -> PersonSpec:
        return self._find(self.people, "person_id", person_id, "person")

    def camera(self, name: str) -> CameraSpec:
        return self._find(self.cameras, "name", name, "camera")

    def _find[T](self, items: Iterable[T], attr: str, value: str, what: str) -> T:
        """The item whose ``attr`` is ``value``; KeyError naming ``what`` if there is none."""
        for item in items:
            if getattr(item, attr) == value:
                return item
        raise KeyError(f"no {what} {value!r} in scenario {self.name!r}")

    def bounds(self, margin: float = 0.0) -> tuple[float, float, float, float]:
        """``(x_min, x_max, y_min, y_max)`` of everything in the room (walls, furniture, areas)."""
        pts = [w.corners() for w in self.walls]
        pts += [f.corners() for f in self.furniture]
        pts += [np.asarray(p, dtype=float) for p in self.area_polygons.values()]
        pts.append(np.asarray([self.robot.start[:2]]))
        allp = np.concatenate(pts, axis=0)
        lo = allp.min(axis=0) - margin
        hi = allp.max(axis=0) + margin
        return float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])

    def static_map(self, resolution: float = 0.05) -> StaticMap:
        """Occupancy grid of the walls and occluders (not furniture, people or the robot) over
        :meth:`bounds` with a 0.5 m margin; a cell is occupied when its centre lies within half a
        cell of a wall's box."""
        x0, x1, y0, y1 = self.bounds(margin=0.5)
        w = int(math.ceil((x1 - x0) / resolution))
        h = int(math.ceil((y1 - y0) / resolution))
        xs = x0 + (np.arange(w) + 0.5) * resolution
        ys = y0 + (np.arange(h) + 0.5) * resolution
        gx, gy = np.meshgrid(xs, ys)
        occ = np.zeros((h, w), dtype=bool)
        for wall in self.walls:
            cx, cy, th = wall.pose
            c, s = math.cos(th), math.sin(th)
            dx, dy = gx - cx, gy - cy
            along = c * dx + s * dy
            across = -s * dx + c * dy
            half_len = 0.5 * (wall.length + wall.thickness) + 0.5 * resolution
            half_th = 0.5 * wall.thickness + 0.5 * resolution
            occ |= (np.abs(along) <= half_len) & (np.abs(across) <= half_th)
        return StaticMap(occupancy=occ, resolution=float(resolution), origin=(float(x0), float(y0)))
