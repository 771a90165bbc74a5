"""Scenario files: one YAML file describes a simulated run (SPEC section 8).

A scenario holds the room (walls and occluding walls), the external cameras, the robot start, the
furniture, the pickup and layout areas, the layout slots, the people (scripted walkers or a
co-carrier) and the run's limits. :func:`load_scenario` reads and validates a file; any problem
raises :class:`ScenarioError` with ONE line ``"<file>: <dotted.key>: <what is wrong>"``, e.g.
``lab.yaml: furniture[2].pose: expected 3 numbers [x, y, theta], got 2``.

The schema is documented in ``docs/scenarios.md``. Units are metres, radians (poses) and degrees
(camera field of view only). The built-in scenarios ``lab``, ``corner`` and ``carry`` live in
``anticipate/scenarios/``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import yaml

from anticipate.errors import UserError
from anticipate.geometry import polygon_area, rectangle_corners
from anticipate.scene import Area, Layout, ObjectClass, Slot

__all__ = [
    "ScenarioError",
    "WallSpec",
    "CameraSpec",
    "RobotSpec",
    "FurnitureSpec",
    "SlotSpec",
    "WaypointSpec",
    "PersonSpec",
    "Scenario",
    "BUILTIN_SCENARIOS",
    "DEFAULT_SIZES",
    "FURNITURE_MASS",
    "ROBOT_MODELS",
    "ROBOT_RADIUS",
    "PERSON_RADIUS",
    "PERSON_SPEED_RANGE",
    "AREA_NAMES",
    "load_scenario",
    "scenario_from_dict",
    "builtin_scenario_path",
]

SCENARIO_DIR = Path(__file__).parent / "scenarios"
BUILTIN_SCENARIOS: tuple[str, ...] = ("lab", "corner", "carry")
"""Names that :func:`load_scenario` resolves to the YAML files shipped with the package."""

DEFAULT_SIZES: dict[str, tuple[float, float, float]] = {
    "table": (1.6, 0.8, 0.75),
    "chair": (0.5, 0.5, 0.9),
}
"""Default ``(length, width, height)`` per class; a chair's height is its backrest top."""

FURNITURE_MASS: dict[str, float] = {"table": 15.0, "chair": 5.0}
"""Mass per class, kg (SPEC section 7)."""

ROBOT_MODELS: tuple[str, ...] = ("tiago", "hsr")
ROBOT_RADIUS: dict[str, float] = {"tiago": 0.27, "hsr": 0.215}
"""Footprint radius per robot model (used to check the start against walls)."""

PERSON_RADIUS = 0.25
PERSON_SPEED_RANGE = (0.8, 1.6)
"""Walking speeds a scripted person may have, m/s (SPEC section 7)."""

AREA_NAMES: tuple[str, ...] = ("table_pickup", "chair_pickup", "layout")
PERSON_ROLES: tuple[str, ...] = ("scripted", "co-carrier")

DEFAULT_WALL_THICKNESS = 0.2
DEFAULT_WALL_HEIGHT = 2.2
DEFAULT_CAMERA_FOV = 60.0
DEFAULT_CAMERA_SIZE = (640, 480)

#: Two pieces of furniture may stand this close without counting as overlapping (m).
_OVERLAP_TOLERANCE = 0.005


class ScenarioError(UserError, ValueError):
    """A scenario file that cannot be used; the message is ``"<file>: <key>: <problem>"``."""


# ---------------------------------------------------------------------------------------------
# Specs
# ---------------------------------------------------------------------------------------------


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
        height: Image height, pixels.
    """

    name: str
    position: tuple[float, float, float]
    look_at: tuple[float, float, float]
    fov: float = DEFAULT_CAMERA_FOV
    width: int = DEFAULT_CAMERA_SIZE[0]
    height: int = DEFAULT_CAMERA_SIZE[1]


@dataclass(frozen=True)
class RobotSpec:
    """Which robot and where it starts.

    Attributes:
        model: One of :data:`ROBOT_MODELS`.
        start: ``(x, y, theta)`` at t = 0.
        goal: Optional ``(x, y, theta)`` a navigation run drives to (the ``corner`` scenario).
    """

    model: str
    start: tuple[float, float, float]
    goal: tuple[float, float, float] | None = None

    @property
    def radius(self) -> float:
        return ROBOT_RADIUS[self.model]


@dataclass(frozen=True)
class FurnitureSpec:
    """A piece of furniture at its initial pose.

    Attributes:
        object_id: Unique id (``table_1``...).
        cls: ``table`` or ``chair``.
        pose: ``(x, y, theta)`` in ``map``; for a chair x points the way a seated person faces
            (the backrest is on its -x side).
        size: ``(length, width, height)``; length along the object's x-axis.
    """

    object_id: str
    cls: str
    pose: tuple[float, float, float]
    size: tuple[float, float, float]

    @property
    def mass(self) -> float:
        return FURNITURE_MASS[self.cls]

    def corners(self) -> np.ndarray:
        return rectangle_corners(self.pose, self.size[0], self.size[1])


@dataclass(frozen=True)
class SlotSpec:
    """A layout slot: where an object of class ``cls`` must end up (``pose`` in ``map``)."""

    slot_id: str
    cls: str
    pose: tuple[float, float, float]

    def to_slot(self) -> Slot:
        return Slot(self.slot_id, ObjectClass(self.cls), *self.pose)


@dataclass(frozen=True)
class WaypointSpec:
    """One waypoint of a scripted person: walk to ``xy`` at ``speed`` (m/s), then wait ``wait_s``."""

    xy: tuple[float, float]
    speed: float = 1.2
    wait_s: float = 0.0


@dataclass(frozen=True)
class PersonSpec:
    """A person in the scene.

    Attributes:
        person_id: Unique id.
        start: ``(x, y, theta)`` where the person stands at t = 0.
        role: ``scripted`` (walks ``waypoints``) or ``co-carrier`` (idle until its policy drives it).
        waypoints: The scripted path, in order.
        start_time: Simulated time the scripted walk begins, s.
        loop: Repeat the waypoints forever (the walk returns to the first waypoint).
        params: Free-form parameters of the co-carrier's policy (validated by its own schema).
    """

    person_id: str
    start: tuple[float, float, float]
    role: str = "scripted"
    waypoints: tuple[WaypointSpec, ...] = ()
    start_time: float = 0.0
    loop: bool = False
    params: Mapping[str, Any] = field(default_factory=dict, hash=False, compare=True)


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
        for f in self.furniture:
            if f.object_id == object_id:
                return f
        raise KeyError(f"no furniture {object_id!r} in scenario {self.name!r}")

    def person(self, person_id: str) -> PersonSpec:
        for p in self.people:
            if p.person_id == person_id:
                return p
        raise KeyError(f"no person {person_id!r} in scenario {self.name!r}")

    def camera(self, name: str) -> CameraSpec:
        for c in self.cameras:
            if c.name == name:
                return c
        raise KeyError(f"no camera {name!r} in scenario {self.name!r}")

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


# ---------------------------------------------------------------------------------------------
# Loading and validation
# ---------------------------------------------------------------------------------------------


def builtin_scenario_path(name: str) -> Path:
    """Path of the built-in scenario ``name`` (``lab``, ``corner``, ``carry``)."""
    return SCENARIO_DIR / f"{name}.yaml"


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Reads and validates a scenario.

    Args:
        name_or_path: A built-in name (``lab``, ``corner``, ``carry``) or a path to a YAML file.

    Raises:
        ScenarioError: The file cannot be read, is not YAML, or is malformed or impossible; the
            message names the file, the dotted key and the problem.
    """
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and text_name in BUILTIN_SCENARIOS:
        path = builtin_scenario_path(text_name)
        source = path.name
    else:
        path = Path(name_or_path)
        source = str(path)
    try:
        text = path.read_text()
    except FileNotFoundError:
        hint = f" (built-in scenarios: {', '.join(BUILTIN_SCENARIOS)})" if path.suffix == "" else ""
        raise ScenarioError(f"{source}: cannot read: no such file{hint}") from None
    except (OSError, UnicodeDecodeError) as exc:
        reason = getattr(exc, "strerror", None) or str(exc)
        raise ScenarioError(f"{source}: cannot read: {reason}") from None
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        mark = getattr(exc, "problem_mark", None)
        where = f"line {mark.line + 1}, column {mark.column + 1}" if mark is not None else "top level"
        problem = getattr(exc, "problem", None) or "invalid syntax"
        raise ScenarioError(f"{source}: {where}: not valid YAML: {problem}") from None
    return scenario_from_dict(data, source=source, default_name=path.stem)


def scenario_from_dict(data: Any, source: str = "<scenario>", default_name: str = "scenario") -> Scenario:
    """Validates a parsed scenario mapping (as :func:`load_scenario` does for a file's content)."""
    return _Parser(source).scenario(data, default_name)


_TOP_KEYS = {
    "name": False, "seed": False, "limits": False, "room": True, "cameras": False, "robot": True,
    "furniture": False, "areas": False, "slots": False, "people": False,
}


class _Parser:
    """Walks the YAML tree, raising one ScenarioError at the first problem."""

    def __init__(self, source: str) -> None:
        self.source = source

    def fail(self, key: str, problem: str) -> None:
        raise ScenarioError(f"{self.source}: {key or 'top level'}: {problem}")

    # ---- primitives ---------------------------------------------------------------------
    def mapping(self, value: Any, key: str, allowed: Mapping[str, bool]) -> dict:
        if not isinstance(value, dict):
            self.fail(key, f"expected a mapping, got {_describe(value)}")
        for k in value:
            if not isinstance(k, str) or k not in allowed:
                known = ", ".join(sorted(allowed))
                self.fail(_join(key, str(k)), f"unknown key (known: {known})")
        for k, required in allowed.items():
            if required and k not in value:
                self.fail(_join(key, k), "missing required key")
        return value

    def number(self, value: Any, key: str, *, low: float | None = None, high: float | None = None,
               positive: bool = False) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            self.fail(key, f"expected a number, got {_describe(value)}")
        v = float(value)
        if not math.isfinite(v):
            self.fail(key, f"must be a finite number, got {value!r}")
        if positive and v <= 0.0:
            self.fail(key, f"must be > 0, got {v:g}")
        if low is not None and v < low:
            self.fail(key, f"must be >= {low:g}, got {v:g}")
        if high is not None and v > high:
            self.fail(key, f"must be <= {high:g}, got {v:g}")
        return v

    def integer(self, value: Any, key: str, *, low: int | None = None) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            self.fail(key, f"expected an integer, got {_describe(value)}")
        if low is not None and value < low:
            self.fail(key, f"must be >= {low}, got {value}")
        return int(value)

    def string(self, value: Any, key: str) -> str:
        if not isinstance(value, str) or not value.strip():
            self.fail(key, f"expected a non-empty string, got {_describe(value)}")
        return value

    def boolean(self, value: Any, key: str) -> bool:
        if not isinstance(value, bool):
            self.fail(key, f"expected true or false, got {_describe(value)}")
        return value

    def vector(self, value: Any, key: str, n: int, what: str) -> tuple[float, ...]:
        if not isinstance(value, (list, tuple)):
            self.fail(key, f"expected {n} numbers {what}, got {_describe(value)}")
        if len(value) != n:
            self.fail(key, f"expected {n} numbers {what}, got {len(value)}")
        return tuple(self.number(v, f"{key}[{i}]") for i, v in enumerate(value))

    def pose(self, value: Any, key: str) -> tuple[float, float, float]:
        return self.vector(value, key, 3, "[x, y, theta]")  # type: ignore[return-value]

    def listing(self, value: Any, key: str) -> list:
        if value is None:
            return []
        if not isinstance(value, list):
            self.fail(key, f"expected a list, got {_describe(value)}")
        return value

    def unique(self, ids: list[str], key: str, field_name: str) -> None:
        seen: dict[str, int] = {}
        for i, v in enumerate(ids):
            if v in seen:
                self.fail(f"{key}[{i}].{field_name}", f"duplicate id {v!r} (also {key}[{seen[v]}])")
            seen[v] = i

    # ---- sections -----------------------------------------------------------------------
    def scenario(self, data: Any, default_name: str) -> Scenario:
        if data is None:
            self.fail("", "the file is empty")
        top = self.mapping(data, "", _TOP_KEYS)
        name = self.string(top["name"], "name") if "name" in top else default_name
        seed = self.integer(top.get("seed", 0), "seed", low=0)
        time_s = 600.0
        if "limits" in top:
            limits = self.mapping(top["limits"], "limits", {"time_s": False})
            if "time_s" in limits:
                time_s = self.number(limits["time_s"], "limits.time_s", positive=True)
        walls = self.room(top["room"])
        cameras = self.cameras(top.get("cameras"))
        robot = self.robot(top["robot"])
        furniture = self.furniture(top.get("furniture"))
        areas = self.areas(top.get("areas"))
        slots = self.slots(top.get("slots"))
        people = self.people(top.get("people"))

        # Cross checks: things that are well-formed but impossible.
        wall_boxes = [(i, w, w.corners()) for i, w in enumerate(walls)]
        for i, f in enumerate(furniture):
            self.clear_of_walls(f.corners(), f"furniture[{i}].pose", f"{f.cls} {f.object_id!r}", wall_boxes)
        for i, a in enumerate(furniture):
            for j in range(i + 1, len(furniture)):
                b = furniture[j]
                if _rectangles_overlap(a.corners(), b.corners(), _OVERLAP_TOLERANCE):
                    self.fail(f"furniture[{j}].pose",
                              f"{b.cls} {b.object_id!r} overlaps {a.cls} {a.object_id!r} (furniture[{i}])")
        for i, s in enumerate(slots):
            size = DEFAULT_SIZES[s.cls]
            corners = rectangle_corners(s.pose, size[0], size[1])
            self.clear_of_walls(corners, f"slots[{i}].pose", f"slot {s.slot_id!r}", wall_boxes)
            area = {"table": "table_pickup", "chair": "chair_pickup"}[s.cls]
            if area not in areas:
                self.fail(f"slots[{i}].class",
                          f"a {s.cls} slot needs a pickup area: add areas.{area}")
        self.circle_clear(robot.start[:2], robot.radius, "robot.start", "the robot", wall_boxes)
        if robot.goal is not None:
            self.circle_clear(robot.goal[:2], robot.radius, "robot.goal", "the robot goal", wall_boxes)
        furniture_boxes = [(f, f.corners()) for f in furniture]
        for f, corners in furniture_boxes:
            if _circle_rect_distance(np.asarray(robot.start[:2]), corners) < robot.radius:
                self.fail("robot.start", f"the robot overlaps {f.cls} {f.object_id!r}")
        for i, p in enumerate(people):
            self.circle_clear(p.start[:2], PERSON_RADIUS, f"people[{i}].start",
                              f"person {p.person_id!r}", wall_boxes)
            for f, corners in furniture_boxes:
                if _circle_rect_distance(np.asarray(p.start[:2]), corners) < PERSON_RADIUS:
                    self.fail(f"people[{i}].start", f"person {p.person_id!r} overlaps {f.cls} {f.object_id!r}")
            if math.dist(p.start[:2], robot.start[:2]) < PERSON_RADIUS + robot.radius:
                self.fail(f"people[{i}].start", f"person {p.person_id!r} overlaps the robot's start")
            for j in range(i):
                q = people[j]
                if math.dist(p.start[:2], q.start[:2]) < 2 * PERSON_RADIUS:
                    self.fail(f"people[{i}].start", f"person {p.person_id!r} overlaps person {q.person_id!r}")
            for k, wp in enumerate(p.waypoints):
                self.circle_clear(wp.xy, PERSON_RADIUS * 0.5, f"people[{i}].waypoints[{k}].xy",
                                  f"waypoint of person {p.person_id!r}", wall_boxes)
        for i, c in enumerate(cameras):
            for _, w, corners in wall_boxes:
                if c.position[2] < w.height and _point_in_convex(c.position[:2], corners):
                    self.fail(f"cameras[{i}].position", f"camera {c.name!r} is inside a wall")
        return Scenario(name=name, source=self.source, seed=seed, time_s=time_s, walls=walls,
                        cameras=cameras, robot=robot, furniture=furniture, area_polygons=areas,
                        slots=slots, people=people)

    def clear_of_walls(self, corners: np.ndarray, key: str, what: str, wall_boxes) -> None:
        for i, w, wc in wall_boxes:
            if _rectangles_overlap(corners, wc, 0.0):
                self.fail(key, f"{what} overlaps {_wall_name(w, i)}")

    def circle_clear(self, xy, radius: float, key: str, what: str, wall_boxes) -> None:
        for i, w, wc in wall_boxes:
            if _circle_rect_distance(np.asarray(xy, dtype=float), wc) < radius:
                self.fail(key, f"{what} at ({xy[0]:g}, {xy[1]:g}) is in or within {radius:g} m of "
                               f"{_wall_name(w, i)}")

    def room(self, value: Any) -> tuple[WallSpec, ...]:
        room = self.mapping(value, "room", {"thickness": False, "height": False, "walls": True,
                                            "occluders": False})
        thickness = self.number(room.get("thickness", DEFAULT_WALL_THICKNESS), "room.thickness",
                                positive=True)
        height = self.number(room.get("height", DEFAULT_WALL_HEIGHT), "room.height", positive=True)
        walls: list[WallSpec] = []
        for group, occluder in (("walls", False), ("occluders", True)):
            items = self.listing(room.get(group), f"room.{group}")
            if group == "walls" and not items:
                self.fail("room.walls", "needs at least one wall segment")
            for i, item in enumerate(items):
                walls.append(self.wall(item, f"room.{group}[{i}]", thickness, height, occluder))
        return tuple(walls)

    def wall(self, item: Any, key: str, thickness: float, height: float, occluder: bool) -> WallSpec:
        if isinstance(item, dict):
            m = self.mapping(item, key, {"segment": True, "thickness": False, "height": False})
            seg = self.segment(m["segment"], f"{key}.segment")
            thickness = self.number(m.get("thickness", thickness), f"{key}.thickness", positive=True)
            height = self.number(m.get("height", height), f"{key}.height", positive=True)
        else:
            seg = self.segment(item, key)
        return WallSpec(seg[0], seg[1], thickness, height, occluder)

    def segment(self, value: Any, key: str) -> tuple[tuple[float, float], tuple[float, float]]:
        what = "a segment [[x0, y0], [x1, y1]]"
        if not isinstance(value, list) or len(value) != 2:
            self.fail(key, f"expected {what}, got {_describe(value)}")
        a = self.vector(value[0], f"{key}[0]", 2, "[x, y]")
        b = self.vector(value[1], f"{key}[1]", 2, "[x, y]")
        if math.hypot(b[0] - a[0], b[1] - a[1]) < 1e-6:
            self.fail(key, "the segment has zero length")
        return (a, b)  # type: ignore[return-value]

    def cameras(self, value: Any) -> tuple[CameraSpec, ...]:
        out = []
        keys = {"name": True, "position": True, "look_at": True, "fov": False, "width": False,
                "height": False}
        items = self.listing(value, "cameras")
        for i, item in enumerate(items):
            key = f"cameras[{i}]"
            m = self.mapping(item, key, keys)
            pos = self.vector(m["position"], f"{key}.position", 3, "[x, y, z]")
            look = self.vector(m["look_at"], f"{key}.look_at", 3, "[x, y, z]")
            if np.linalg.norm(np.subtract(look, pos)) < 1e-3:
                self.fail(f"{key}.look_at", "must differ from the camera position")
            fov = self.number(m.get("fov", DEFAULT_CAMERA_FOV), f"{key}.fov", low=5.0, high=170.0)
            width = self.integer(m.get("width", DEFAULT_CAMERA_SIZE[0]), f"{key}.width", low=16)
            height = self.integer(m.get("height", DEFAULT_CAMERA_SIZE[1]), f"{key}.height", low=16)
            out.append(CameraSpec(self.string(m["name"], f"{key}.name"), pos, look, fov, width, height))  # type: ignore[arg-type]
        self.unique([c.name for c in out], "cameras", "name")
        return tuple(out)

    def robot(self, value: Any) -> RobotSpec:
        m = self.mapping(value, "robot", {"model": False, "start": True, "goal": False})
        model = self.string(m.get("model", "tiago"), "robot.model")
        if model not in ROBOT_MODELS:
            self.fail("robot.model", f"unknown robot model {model!r} (known: {', '.join(ROBOT_MODELS)})")
        goal = self.pose(m["goal"], "robot.goal") if "goal" in m else None
        return RobotSpec(model, self.pose(m["start"], "robot.start"), goal)

    def object_class(self, value: Any, key: str) -> str:
        cls = self.string(value, key)
        if cls not in DEFAULT_SIZES:
            self.fail(key, f"unknown class {cls!r} (known: {', '.join(DEFAULT_SIZES)})")
        return cls

    def furniture(self, value: Any) -> tuple[FurnitureSpec, ...]:
        out = []
        keys = {"id": True, "class": True, "pose": True, "size": False}
        for i, item in enumerate(self.listing(value, "furniture")):
            key = f"furniture[{i}]"
            m = self.mapping(item, key, keys)
            cls = self.object_class(m["class"], f"{key}.class")
            size = DEFAULT_SIZES[cls]
            if "size" in m:
                size = self.vector(m["size"], f"{key}.size", 3, "[length, width, height]")
                for k, v in enumerate(size):
                    if v <= 0.0:
                        self.fail(f"{key}.size[{k}]", f"must be > 0, got {v:g}")
            out.append(FurnitureSpec(self.string(m["id"], f"{key}.id"), cls,
                                     self.pose(m["pose"], f"{key}.pose"), tuple(size)))  # type: ignore[arg-type]
        self.unique([f.object_id for f in out], "furniture", "id")
        return tuple(out)

    def areas(self, value: Any) -> dict[str, tuple[tuple[float, float], ...]]:
        if value is None:
            return {}
        m = self.mapping(value, "areas", {n: False for n in AREA_NAMES})
        out = {}
        for name, poly in m.items():
            key = f"areas.{name}"
            items = self.listing(poly, key)
            if len(items) < 3:
                self.fail(key, f"a polygon needs at least 3 vertices [x, y], got {len(items)}")
            verts = tuple(self.vector(v, f"{key}[{k}]", 2, "[x, y]") for k, v in enumerate(items))
            if polygon_area(np.asarray(verts)) < 1e-6:
                self.fail(key, "the polygon is empty (zero area)")
            out[name] = verts
        return out  # type: ignore[return-value]

    def slots(self, value: Any) -> tuple[SlotSpec, ...]:
        out = []
        for i, item in enumerate(self.listing(value, "slots")):
            key = f"slots[{i}]"
            m = self.mapping(item, key, {"id": True, "class": True, "pose": True})
            out.append(SlotSpec(self.string(m["id"], f"{key}.id"),
                                self.object_class(m["class"], f"{key}.class"),
                                self.pose(m["pose"], f"{key}.pose")))
        self.unique([s.slot_id for s in out], "slots", "id")
        return tuple(out)

    def people(self, value: Any) -> tuple[PersonSpec, ...]:
        out = []
        keys = {"id": True, "start": True, "role": False, "waypoints": False, "start_time": False,
                "loop": False, "params": False}
        lo, hi = PERSON_SPEED_RANGE
        for i, item in enumerate(self.listing(value, "people")):
            key = f"people[{i}]"
            m = self.mapping(item, key, keys)
            role = self.string(m.get("role", "scripted"), f"{key}.role")
            if role not in PERSON_ROLES:
                self.fail(f"{key}.role", f"unknown role {role!r} (known: {', '.join(PERSON_ROLES)})")
            waypoints = []
            for k, w in enumerate(self.listing(m.get("waypoints"), f"{key}.waypoints")):
                wkey = f"{key}.waypoints[{k}]"
                wm = self.mapping(w, wkey, {"xy": True, "speed": False, "wait_s": False})
                speed = self.number(wm.get("speed", 1.2), f"{wkey}.speed")
                if not lo <= speed <= hi:
                    self.fail(f"{wkey}.speed", f"walking speed must be within {lo:g}-{hi:g} m/s, got {speed:g}")
                waypoints.append(WaypointSpec(self.vector(wm["xy"], f"{wkey}.xy", 2, "[x, y]"),  # type: ignore[arg-type]
                                              speed, self.number(wm.get("wait_s", 0.0), f"{wkey}.wait_s", low=0.0)))
            if role == "scripted" and not waypoints:
                self.fail(f"{key}.waypoints", "a scripted person needs at least one waypoint "
                                              "(or role: co-carrier)")
            if role == "co-carrier" and waypoints:
                self.fail(f"{key}.waypoints", "a co-carrier is driven by its policy: no waypoints")
            params = m.get("params", {}) or {}
            if not isinstance(params, dict):
                self.fail(f"{key}.params", f"expected a mapping, got {_describe(params)}")
            if params and role != "co-carrier":
                self.fail(f"{key}.params", "only a co-carrier takes params")
            _check_finite_tree(self, params, f"{key}.params")
            out.append(PersonSpec(
                person_id=self.string(m["id"], f"{key}.id"),
                start=self.pose(m["start"], f"{key}.start"),
                role=role, waypoints=tuple(waypoints),
                start_time=self.number(m.get("start_time", 0.0), f"{key}.start_time", low=0.0),
                loop=self.boolean(m.get("loop", False), f"{key}.loop"),
                params=dict(params)))
        self.unique([p.person_id for p in out], "people", "id")
        return tuple(out)


def _check_finite_tree(parser: _Parser, value: Any, key: str) -> None:
    if isinstance(value, float) and not math.isfinite(value):
        parser.fail(key, f"must be a finite number, got {value!r}")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite_tree(parser, v, f"{key}.{k}")
    elif isinstance(value, list):
        for k, v in enumerate(value):
            _check_finite_tree(parser, v, f"{key}[{k}]")


def _join(prefix: str, key: str) -> str:
    return f"{prefix}.{key}" if prefix else key


def _describe(value: Any) -> str:
    if value is None:
        return "nothing"
    if isinstance(value, bool):
        return f"{str(value).lower()} (a boolean)"
    if isinstance(value, (list, tuple)):
        return f"a list of {len(value)}"
    if isinstance(value, dict):
        return "a mapping"
    if isinstance(value, str):
        return f"the string {value!r}"
    return f"{value!r} ({type(value).__name__})"


def _wall_name(w: WallSpec, index: int) -> str:
    kind = "occluder" if w.occluder else "wall"
    return (f"{kind} [[{w.start[0]:g}, {w.start[1]:g}], [{w.end[0]:g}, {w.end[1]:g}]]")


def _rectangles_overlap(a: np.ndarray, b: np.ndarray, tolerance: float) -> bool:
    """Separating-axis test of two convex quadrilaterals; ``tolerance`` m of overlap is allowed."""
    for poly in (a, b):
        for k in range(len(poly)):
            edge = poly[(k + 1) % len(poly)] - poly[k]
            axis = np.array([-edge[1], edge[0]])
            n = np.linalg.norm(axis)
            if n < 1e-12:
                continue
            axis /= n
            pa, pb = a @ axis, b @ axis
            if pa.max() <= pb.min() + tolerance or pb.max() <= pa.min() + tolerance:
                return False
    return True


def _point_in_convex(p, poly: np.ndarray) -> bool:
    p = np.asarray(p, dtype=float)
    sign = 0.0
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        cross = (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
        if cross != 0.0:
            if sign == 0.0:
                sign = np.sign(cross)
            elif np.sign(cross) != sign:
                return False
    return True


def _circle_rect_distance(p: np.ndarray, poly: np.ndarray) -> float:
    """Distance from point ``p`` to a convex polygon (0 inside)."""
    if _point_in_convex(p, poly):
        return 0.0
    best = math.inf
    for k in range(len(poly)):
        a, b = poly[k], poly[(k + 1) % len(poly)]
        ab = b - a
        t = float(np.clip(np.dot(p - a, ab) / max(np.dot(ab, ab), 1e-12), 0.0, 1.0))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best
