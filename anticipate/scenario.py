"""Scenario files: one YAML file describes a simulated run.

A scenario holds the room (walls and occluding walls), the external cameras, the robot start, the
furniture, the pickup and layout areas, the layout slots, the people (scripted walkers or a
co-carrier, with the co-carrier's parameters) and the run's limits. :func:`load_scenario` reads
and validates a file completely, before anything runs: the file's size and nesting depth, every
key and value (:mod:`anticipate.validation`, with the bounds of :mod:`anticipate.scenario_specs`)
and the geometry (:mod:`anticipate.scenario_checks`). Any problem raises :class:`ScenarioError`
with ONE line ``"<file>: <dotted.key>: <what is wrong>"``, e.g.
``lab.yaml: furniture[2].pose: expected 3 numbers [x, y, theta], got 2``.

The schema is documented in ``docs/scenarios.md``. The built-in scenarios ``lab``, ``lab25``, ``corner`` and
``carry`` live in ``anticipate/scenarios/``.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from anticipate.cocarrier_params import CoCarrierParams
from anticipate.errors import ValidationError
from anticipate.geometry import polygon_area
from anticipate.scenario_checks import check_scenario
from anticipate.scenario_specs import (
    AREA_NAMES,
    COORDINATE_LIMIT,
    DEFAULT_WALL_HEIGHT,
    DEFAULT_WALL_THICKNESS,
    MAX_CAMERAS,
    MAX_SEED,
    CameraSpec,
    FurnitureSpec,
    GeneratorSpec,
    PersonSpec,
    RobotSpec,
    Scenario,
    SlotSpec,
    WallSpec,
)
from anticipate.scene import Area, Layout
from anticipate.validation import REQUIRED, Invalid, Rule, bounded, from_mapping, ruled, sequence
from anticipate.yaml_reader import load_yaml_mapping

__all__ = [
    "ScenarioError",
    "BUILTIN_SCENARIOS",
    "SCENARIO_DIR",
    "MAX_SEED",
    "TIME_LIMIT_RANGE",
    "MAX_WALLS",
    "MAX_FURNITURE",
    "MAX_SLOTS",
    "MAX_PEOPLE",
    "MAX_POLYGON_VERTICES",
    "LimitsSpec",
    "WallEntry",
    "RoomSpec",
    "AreasSpec",
    "ScenarioFile",
    "LayoutFile",
    "builtin_scenario_path",
    "load_scenario",
    "scenario_from_dict",
    "load_layout_file",
]

SCENARIO_DIR = Path(__file__).parent / "scenarios"
BUILTIN_SCENARIOS: tuple[str, ...] = ("lab", "lab25", "corner", "carry")
"""Names that :func:`load_scenario` resolves to the YAML files shipped with the package."""

TIME_LIMIT_RANGE: tuple[float, float] = (0.1, 86400.0)
"""Bounds of a run's simulated time limit (a file's ``limits.time_s``, a command's ``--max-time``), s."""

MAX_WALLS = 500
"""Most walls, and most occluders, of a room."""

MAX_FURNITURE = 100
"""Most pieces of furniture of a scenario."""

MAX_SLOTS = 100
"""Most slots of a layout."""

MAX_PEOPLE = 50
"""Most people of a scenario."""

MAX_POLYGON_VERTICES = 100
"""Most vertices of an area's polygon."""

_C = COORDINATE_LIMIT
_POINT_RULE = Rule(low=-_C, high=_C, unit="m", what="numbers [x, y]")
_POLYGON = Rule(min_items=3, max_items=MAX_POLYGON_VERTICES, what="vertices [x, y]", item=_POINT_RULE)
_WALLS = Rule(what="wall segments", max_items=MAX_WALLS, item=Rule(shorthand="segment"))


class ScenarioError(ValidationError):
    """A scenario file that cannot be used; the message is ``"<file>: <key>: <problem>"``."""


# ---- the file's shape, where it differs from the scenario's ---------------------------------


@dataclass(frozen=True)
class LimitsSpec:
    """``limits``: the run's limits."""

    time_s: float = bounded(600.0, *TIME_LIMIT_RANGE, unit="s")
    """Limit on the simulated duration, s."""


@dataclass(frozen=True)
class WallEntry:
    """One entry of ``room.walls`` or ``room.occluders``: a segment ``[[x0, y0], [x1, y1]]`` (the
    wall's centre line), or a mapping with the segment and its own thickness and height."""

    segment: tuple[tuple[float, float], tuple[float, float]] = ruled(
        REQUIRED, Rule(what="points [[x0, y0], [x1, y1]]", item=_POINT_RULE))
    thickness: float | None = bounded(None, 0.01, 2.0, unit="m")
    """Thickness, m (None: the room's)."""
    height: float | None = bounded(None, 0.1, 20.0, unit="m")
    """Height, m (None: the room's)."""

    def validate(self) -> None:
        """Checks across fields: a segment of non-zero length."""
        (x0, y0), (x1, y1) = self.segment
        if math.hypot(x1 - x0, y1 - y0) < 1e-6:
            raise Invalid("segment", "the segment has zero length")


@dataclass(frozen=True, kw_only=True)
class RoomSpec:
    """``room``: the walls (required) and occluders, with their default thickness and height."""

    thickness: float = bounded(DEFAULT_WALL_THICKNESS, 0.01, 2.0, unit="m")
    """Default wall thickness, m."""
    height: float = bounded(DEFAULT_WALL_HEIGHT, 0.1, 20.0, unit="m")
    """Default wall height, m."""
    walls: tuple[WallEntry, ...] = ruled(REQUIRED, dataclasses.replace(_WALLS, min_items=1))
    """The outer walls (at least one)."""
    occluders: tuple[WallEntry, ...] = ruled((), _WALLS)
    """Interior walls that hide people."""

    def wall_specs(self) -> tuple[WallSpec, ...]:
        """The walls, then the occluders, with the room's thickness and height where they give none."""
        out = []
        for entries, occluder in ((self.walls, False), (self.occluders, True)):
            for e in entries:
                thickness = self.thickness if e.thickness is None else e.thickness
                height = self.height if e.height is None else e.height
                out.append(WallSpec(e.segment[0], e.segment[1], thickness, height, occluder))
        return tuple(out)


@dataclass(frozen=True)
class AreasSpec:
    """``areas``: polygons of at least 3 ``[x, y]`` vertices with a non-zero area."""

    table_pickup: tuple[tuple[float, float], ...] | None = ruled(None, _POLYGON)
    chair_pickup: tuple[tuple[float, float], ...] | None = ruled(None, _POLYGON)
    layout: tuple[tuple[float, float], ...] | None = ruled(None, _POLYGON)

    def validate(self) -> None:
        """Checks across fields: no empty polygon."""
        for name, poly in self.polygons().items():
            if polygon_area(np.asarray(poly)) < 1e-6:
                raise Invalid(name, "the polygon is empty (zero area)")

    def polygons(self) -> dict[str, tuple[tuple[float, float], ...]]:
        """Area name -> vertices, of the areas given."""
        named = {name: getattr(self, name) for name in AREA_NAMES}
        return {name: poly for name, poly in named.items() if poly is not None}


@dataclass(frozen=True, kw_only=True)
class ScenarioFile:
    """A scenario file's top level (required: ``room``, ``robot``)."""

    name: str | None = None
    """Scenario name (None: the file's name)."""
    seed: int = bounded(0, 0, MAX_SEED)
    """Default random seed of the run."""
    limits: LimitsSpec = field(default_factory=LimitsSpec)
    room: RoomSpec
    cameras: tuple[CameraSpec, ...] = sequence((), max_items=MAX_CAMERAS, what="cameras", unique="name")
    robot: RobotSpec
    furniture: tuple[FurnitureSpec, ...] = sequence((), max_items=MAX_FURNITURE, what="pieces of furniture",
                                                    unique="object_id")
    areas: AreasSpec = field(default_factory=AreasSpec)
    slots: tuple[SlotSpec, ...] = sequence((), max_items=MAX_SLOTS, what="slots", unique="slot_id")
    people: tuple[PersonSpec, ...] = sequence((), max_items=MAX_PEOPLE, what="people", unique="person_id")
    generator: GeneratorSpec | None = None
    """How ``anticipate scenario generate`` made the file (None: written by hand)."""

    def scenario(self, source: str, default_name: str) -> Scenario:
        """The :class:`Scenario` it describes (a co-carrier without ``params`` gets the defaults)."""
        people = tuple(dataclasses.replace(p, params=CoCarrierParams())
                       if p.role == "co-carrier" and p.params is None else p for p in self.people)
        return Scenario(name=self.name or default_name, source=source, seed=self.seed,
                        time_s=self.limits.time_s, walls=self.room.wall_specs(), cameras=self.cameras,
                        robot=self.robot, furniture=self.furniture, area_polygons=self.areas.polygons(),
                        slots=self.slots, people=people, generator=self.generator)


@dataclass(frozen=True)
class LayoutFile:
    """A layout file of ``anticipate run --layout``: a scenario's ``slots`` and ``areas``."""

    slots: tuple[SlotSpec, ...] = sequence(REQUIRED, max_items=MAX_SLOTS, what="slots", unique="slot_id")
    areas: AreasSpec = field(default_factory=AreasSpec)


# ---- loading --------------------------------------------------------------------------------


def builtin_scenario_path(name: str) -> Path:
    """Path of the built-in scenario ``name`` (``lab``, ``lab25``, ``corner``, ``carry``)."""
    return SCENARIO_DIR / f"{name}.yaml"


def load_scenario(name_or_path: str | Path) -> Scenario:
    """Reads and validates a scenario.

    Args:
        name_or_path: A built-in name (``lab``, ``lab25``, ``corner``, ``carry``) or a path to a YAML file.

    Raises:
        ScenarioError: The file cannot be read, is too large or too deeply nested, is not YAML,
            or is malformed or impossible; the message names the file, the dotted key and the
            problem.
    """
    text_name = str(name_or_path)
    if isinstance(name_or_path, str) and text_name in BUILTIN_SCENARIOS:
        path = builtin_scenario_path(text_name)
        source = path.name
    else:
        path = Path(name_or_path)
        source = str(path)
    if path.suffix == "" and not path.exists():
        raise ScenarioError(f"{source}: cannot read: no such file "
                            f"(built-in scenarios: {', '.join(BUILTIN_SCENARIOS)})")
    data = load_yaml_mapping(path, error=ScenarioError, source=source, allow_empty=False)
    return scenario_from_dict(data, source=source, default_name=path.stem)


def scenario_from_dict(data: Any, source: str = "<scenario>", default_name: str = "scenario") -> Scenario:
    """Validates a parsed scenario mapping (as :func:`load_scenario` does for a file's content)."""
    if data is None:
        raise ScenarioError(f"{source}: top level: the file is empty")
    parsed = from_mapping(ScenarioFile, data, source=source, error=ScenarioError)
    scenario = parsed.scenario(source, default_name)
    try:
        check_scenario(scenario)
    except Invalid as bad:
        raise ScenarioError(f"{source}: {bad.key}: {bad.problem}") from None
    return scenario


def load_layout_file(path: str | Path) -> tuple[Layout, dict[str, Area]]:
    """``(Layout, {area name: Area})`` from a YAML file with ``slots`` and ``areas`` (the same
    syntax as a scenario's).

    Raises:
        ScenarioError: One line naming the file and key when it is unreadable or malformed.
    """
    data = load_yaml_mapping(path, error=ScenarioError, allow_empty=False)
    parsed = from_mapping(LayoutFile, data, source=str(path), error=ScenarioError)
    areas = parsed.areas.polygons()
    return Layout([s.to_slot() for s in parsed.slots]), {n: Area(n, poly) for n, poly in areas.items()}
