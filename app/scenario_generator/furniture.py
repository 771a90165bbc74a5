"""The floor each piece of furniture and each slot keeps free, and the pickup areas' furniture.

The clearances (:class:`Clearances`) come from the robot's footprint
(:mod:`anticipate.robot.model`), the carry geometry (``pickup.delta_grasp``: the robot's base
centre from a table's centre while it holds one end; the co-carrier's ``stand_off`` from the
other end) and the chair grasp (``chair.standoff``, behind the backrest), plus the 0.5 m the
robot keeps from everything while it drives on its own (:data:`CLEARANCE`). With the defaults
and the TIAGo++ (radius 0.27 m):

* a table slot's end keeps 1.82 m from every other slot: the robot holding it (0.72 m beyond the
  end) and the co-carrier at the next table's end (0.6 m), back to back, with 0.5 m to spare;
* a table slot's side keeps 1.34 m from every other slot (the robot passes with 0.4 m each side);
* a table's end keeps 1.22 m from walls and, in the pickup area, from the other tables (the robot
  at the end and its clearance); a table slot's side keeps 0.8 m from walls (a person passes);
* a chair (slot or in its pickup area) keeps 1.24 m behind its backrest free of walls, slots
  and furniture (the robot grasping it from behind: 0.74 m, and its clearance).

Chair slots stand at a table's side, facing it, 0.1 m from its edge (as in the ``lab``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from anticipate.app.scenario_generator.room import Room
from anticipate.app.scenario_generator.shapes import Box, any_overlap
from anticipate.cocarrier_params import CoCarrierParams
from anticipate.config import Config
from anticipate.furniture import CHAIR_SIZE, TABLE_SIZE
from anticipate.robot.model import ROBOT_MODELS
from anticipate.scenario_specs import PERSON_RADIUS

__all__ = [
    "CLEARANCE",
    "AREA_GAP",
    "FURNITURE_GAP",
    "CHAIR_TABLE_GAP",
    "Clearances",
    "table_box",
    "chair_box",
    "chair_back_zone",
    "place_pickup",
]

CLEARANCE = 0.5
"""What the robot keeps from furniture, walls and people while it drives on its own, m."""

AREA_GAP = 2.0
"""A lane between two areas, m: wider than the grasp floor a piece of furniture or a slot near an
area's edge needs beyond it (at most 1.3 m)."""

FURNITURE_GAP = 0.05
"""Least gap between two pieces of furniture in a pickup area, m (the ``lab`` has tables 5 cm apart)."""

CHAIR_TABLE_GAP = 0.1
"""A chair slot's front edge from its table's side, m."""

_PASS_MARGIN = 0.4
"""Room either side of the robot passing between two slots, m."""

_CHAIR_SIDE = 0.3
"""A chair's sides and front keep this from walls, m."""

_PICKUP_SIDE_WALL = 0.3
"""A table in its pickup area keeps this from walls at its sides, m."""


@dataclass(frozen=True)
class Clearances:
    """Free floor round tables, chairs and slots, m (see the module's description)."""

    robot_radius: float
    robot_at_table_end: float
    person_at_table_end: float
    robot_behind_chair: float
    table_end: float
    table_side: float
    table_end_wall: float
    table_side_wall: float
    chair_back: float

    @classmethod
    def of(cls, robot: str, config: Config | None = None) -> Clearances:
        """The clearances for robot model ``robot`` with ``config``'s carry and chair geometry."""
        cfg = config or Config()
        radius = ROBOT_MODELS[robot].footprint_radius
        robot_end = cfg.pickup.delta_grasp - 0.5 * TABLE_SIZE[0] + radius
        person_end = CoCarrierParams().stand_off + PERSON_RADIUS
        behind = cfg.chair.standoff + radius - 0.5 * CHAIR_SIZE[0]
        return cls(robot_radius=radius, robot_at_table_end=robot_end, person_at_table_end=person_end,
                   robot_behind_chair=behind,
                   table_end=robot_end + person_end + CLEARANCE,
                   table_side=2.0 * radius + 2.0 * _PASS_MARGIN,
                   table_end_wall=robot_end + CLEARANCE,
                   table_side_wall=2.0 * PERSON_RADIUS + 0.3,
                   chair_back=behind + CLEARANCE)


def table_box(x: float, y: float, yaw: float) -> Box:
    return Box(x, y, yaw, TABLE_SIZE[0], TABLE_SIZE[1])


def chair_box(x: float, y: float, yaw: float) -> Box:
    """A chair facing ``yaw`` (its backrest on the -x side)."""
    return Box(x, y, yaw, CHAIR_SIZE[0], CHAIR_SIZE[1])


def chair_back_zone(chair: Box, depth: float) -> Box:
    """The floor ``depth`` m deep behind a chair's backrest (0.2 m wider each side)."""
    back = Box(chair.x, chair.y, chair.yaw, depth, chair.width + 0.4)
    return back.shifted(-(0.5 * chair.length + 0.5 * depth))


def _pickup_clear(item: Box, cls: str, placed: list[tuple[str, Box]], room: Room, clear: Clearances) -> bool:
    """Whether ``item`` can join the furniture ``placed`` in a pickup area."""
    if any_overlap(item.grown(FURNITURE_GAP), [b for _, b in placed]):
        return False
    if cls == "table":
        ends = item.grown(clear.table_end_wall, 0.0)
        if any_overlap(ends, [b for _, b in placed]):
            return False
        if not room.fits(item.grown(clear.table_end_wall, _PICKUP_SIDE_WALL)):
            return False
    else:
        back = chair_back_zone(item, clear.chair_back)
        if any_overlap(back, [b for _, b in placed]) or not room.fits(back) or not room.fits(item, _CHAIR_SIDE):
            return False
    for other_cls, other in placed:  # the others' grasp floor stays free of the newcomer
        zone = (other.grown(clear.table_end_wall, 0.0) if other_cls == "table"
                else chair_back_zone(other, clear.chair_back))
        if item.overlaps(zone):
            return False
    return True


def place_pickup(rng: np.random.Generator, room: Room, cls: str, count: int, clear: Clearances,
                 keep_out: list[Box], side: int | None = None, tries: int = 40) -> tuple[Box, list[Box]] | None:
    """A pickup area (an axis-aligned rectangle) and ``count`` pieces of class ``cls`` in it.

    The area lies in the room, :data:`AREA_GAP` clear of the other areas (the
    boxes of ``keep_out``: the callers grow them), on ``side`` of the room's partition when
    there is one; each piece at any yaw (half of the pieces share one yaw, give or take 3
    degrees, as furniture put away). None when it does not fit.
    """
    unit = 3.6 if cls == "table" else 2.0  # floor per piece, m^2, before the area grows
    for attempt in range(tries):
        target = (4.0 if cls == "table" else 3.0) + unit * max(count, 1) * (1.0 + 0.25 * (attempt // 8))
        aspect = rng.uniform(0.6, 1.6)
        a = round(math.sqrt(target * aspect), 1)
        b = round(max(target / a, 2.0), 1)
        a = max(a, 2.0)
        lo, hi = room.outline.min(axis=0), room.outline.max(axis=0)
        x = round(float(rng.uniform(lo[0] + 0.5 * a, hi[0] - 0.5 * a)), 2) if hi[0] - lo[0] > a else None
        y = round(float(rng.uniform(lo[1] + 0.5 * b, hi[1] - 0.5 * b)), 2) if hi[1] - lo[1] > b else None
        if x is None or y is None:
            continue
        area = Box(x, y, 0.0, a, b)
        if not room.fits(area, 0.3) or any_overlap(area, keep_out):
            continue
        if side is not None and room.partition is not None and room.partition.side(area) != side:
            continue
        items = _fill(rng, room, area, cls, count, clear)
        if items is not None:
            return area, items
    return None


def _fill(rng: np.random.Generator, room: Room, area: Box, cls: str, count: int,
          clear: Clearances) -> list[Box] | None:
    shared = float(rng.uniform(0.0, 2.0 * math.pi))
    placed: list[tuple[str, Box]] = []
    size = TABLE_SIZE if cls == "table" else CHAIR_SIZE
    for k in range(count):
        for _ in range(200):
            if k % 2 == 0:
                yaw = shared + float(rng.normal(0.0, math.radians(3.0)))
            else:
                yaw = float(rng.uniform(0.0, 2.0 * math.pi))
            yaw = round(yaw % (2.0 * math.pi), 3)
            hx, hy = 0.5 * (area.length - size[0] * 0.5), 0.5 * (area.width - size[0] * 0.5)
            x = round(area.x + float(rng.uniform(-hx, hx)), 2)
            y = round(area.y + float(rng.uniform(-hy, hy)), 2)
            item = table_box(x, y, yaw) if cls == "table" else chair_box(x, y, yaw)
            if not all(area.contains(c) for c in item.corners()):
                continue
            if _pickup_clear(item, cls, placed, room, clear):
                placed.append((cls, item))
                break
        else:
            return None
    return [b for _, b in placed]
