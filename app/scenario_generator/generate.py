"""``generate(seed, options)``: a scenario file from a seed, checked before it is handed out.

The seed fixes everything (one :func:`numpy.random.default_rng` stream, drawn in a fixed order;
the text written in a fixed layout): the same seed and options give the same bytes. First the
counts and choices are drawn (:class:`_Draw`, kept for every attempt), then a room is built up
in order: outline, partition (``narrow_gap``), occluders, the layout's slots, the walls round a
slot (``walled_slot``), the table and chair pickup areas with their furniture, the robot, the
co-carrier, the walkers. A stage that does not fit starts a new room (at most
:data:`MAX_ATTEMPTS`). A room that fits is checked as any file is: the scenario loader (schema
and geometry), reachability on the static map (:mod:`~anticipate.app.scenario_generator.reach`:
every slot and piece of furniture reachable, or exactly the slots meant to be unreachable), and
the cameras are placed and their coverage counted
(:mod:`~anticipate.app.scenario_generator.cameras`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import yaml

from anticipate.app.scenario_generator.cameras import CAMERA_FOV, CAMERA_SIZE, PlacedCamera, place_cameras
from anticipate.app.scenario_generator.coverage import CoverageReport, coverage_points
from anticipate.app.scenario_generator.emit import dump
from anticipate.app.scenario_generator.furniture import AREA_GAP, Clearances, place_pickup
from anticipate.app.scenario_generator.layouts import (
    SlotPlan,
    arrange_tables,
    attach_chairs,
    extent,
    place_layout,
)
from anticipate.app.scenario_generator.options import SLOT_CHOICES, GeneratorError, GeneratorOptions
from anticipate.app.scenario_generator.people import Walker, cocarrier_start, robot_start, walkers
from anticipate.app.scenario_generator.reach import unreachable
from anticipate.app.scenario_generator.room import (
    LOW_WALL_THICKNESS,
    Room,
    add_occluders,
    add_partition,
    enclose,
    make_room,
)
from anticipate.app.scenario_generator.shapes import Box
from anticipate.config import Config
from anticipate.scenario import ScenarioError, scenario_from_dict
from anticipate.scenario_specs import (
    DEFAULT_WALL_HEIGHT,
    DEFAULT_WALL_THICKNESS,
    GENERATED_ARRANGEMENTS,
    GENERATED_SHAPES,
    UNREACHABLE_KINDS,
    Scenario,
)

__all__ = ["MAX_ATTEMPTS", "GeneratedScenario", "generate"]

MAX_ATTEMPTS = 60
"""Rooms tried before the generator gives up on a seed and its options."""

_ENCLOSURE_SIDE = 0.5
"""The walls round a walled-off slot stand this far from its sides, m."""


@dataclass(frozen=True)
class GeneratedScenario:
    """A generated scenario.

    Attributes:
        seed: The seed.
        text: The YAML file's text.
        scenario: The scenario it loads as.
        coverage: The cameras' coverage of the grid.
        attempts: Rooms tried.
        summary: What was generated, in a line.
    """

    seed: int
    text: str
    scenario: Scenario
    coverage: CoverageReport
    attempts: int
    summary: str


@dataclass(frozen=True)
class _Draw:
    tables: int
    slots: int
    chairs: int
    walkers: int
    shape: str
    arrangement: str
    unreachable: str | None
    slot_choice: str
    subject: str


class _NoFit(Exception):
    """A stage of the room does not fit: try another room."""


def _draw(rng: np.random.Generator, o: GeneratorOptions) -> _Draw:
    tables = o.tables if o.tables is not None else int(rng.integers(1, 7))
    if o.extra_tables is not None:
        extra = o.extra_tables
    else:
        extra = 0 if tables == 1 or rng.uniform() < 0.6 else int(rng.integers(1, min(2, tables - 1) + 1))
    if extra >= tables:
        raise GeneratorError(f"--extra-tables: must be fewer than the tables ({tables}), got {extra}")
    kind = o.unreachable
    if kind == "any":
        kind = str(rng.choice(UNREACHABLE_KINDS))
    slots = tables - extra
    chairs = o.chairs if o.chairs is not None else int(rng.integers(0, 5))
    if kind == "walled_slot" and slots == 1 and chairs > 0:
        if o.chairs is not None:
            raise GeneratorError("--unreachable walled_slot walls off the only table slot: its chairs need "
                                 "another table slot (more --tables, or --chairs 0)")
        chairs = 0
    walker_count = o.walkers if o.walkers is not None else int(rng.integers(0, 5))
    shape = o.shape if o.shape != "any" else str(rng.choice(GENERATED_SHAPES))
    arrangement = o.arrangement if o.arrangement != "any" else str(rng.choice(GENERATED_ARRANGEMENTS))
    if o.slot_choice != "any":
        slot_choice = o.slot_choice
    else:  # the plain choices as often as fill_order
        slot_choice = "fill_order" if rng.uniform() < 0.5 else str(rng.choice(SLOT_CHOICES[:2]))
    subject = o.subject if o.subject != "any" else str(rng.choice(["default", "subject_1", "subject_2"]))
    return _Draw(tables, slots, chairs, walker_count, shape, arrangement, kind, slot_choice, subject)


def generate(seed: int, options: GeneratorOptions | None = None, config: Config | None = None) -> GeneratedScenario:
    """The scenario of ``seed`` and ``options``.

    Raises:
        GeneratorError: A bad option, or no room of the options' size fits what they ask for in
            :data:`MAX_ATTEMPTS` attempts.
    """
    options = options or GeneratorOptions()
    options.check()
    cfg = config or Config()
    rng = np.random.default_rng(seed)
    draw = _draw(rng, options)
    clear = Clearances.of(options.robot, cfg)
    reasons: dict[str, int] = {}
    for attempt in range(1, MAX_ATTEMPTS + 1):
        try:
            return _attempt(rng, seed, attempt, draw, options, clear, cfg)
        except _NoFit as why:
            reasons[str(why)] = reasons.get(str(why), 0) + 1
    worst = ", ".join(f"{k} ({n}x)" for k, n in sorted(reasons.items(), key=lambda kv: -kv[1]))
    raise GeneratorError(f"--seed {seed}: no room of --size {options.size[0]:g} {options.size[1]:g} m took "
                         f"{draw.tables} tables, {draw.chairs} chairs and the slots' arrangement {draw.arrangement} in "
                         f"{MAX_ATTEMPTS} attempts ({worst}): try a larger --size or fewer tables")


def _need[T](value: T | None, what: str) -> T:
    if value is None:
        raise _NoFit(what)
    return value


def _attempt(rng: np.random.Generator, seed: int, attempt: int, d: _Draw, o: GeneratorOptions,
             clear: Clearances, cfg: Config) -> GeneratedScenario:
    tables = arrange_tables(rng, d.arrangement, d.slots, clear)
    reserved = frozenset({int(rng.integers(d.slots))}) if d.unreachable == "walled_slot" else frozenset()
    plans = _need(attach_chairs(rng, tables, d.chairs, clear, reserved), "chair slots")
    long_side, short_side = extent(plans)
    margin = 2.0 * (clear.table_end_wall + 0.3)
    room = _need(make_room(rng, d.shape, o.size, (long_side + margin, short_side + margin)),
                 "a room of --size large enough for the layout")
    layout_side = pickup_side = None
    if d.unreachable == "narrow_gap":
        add_partition(rng, room)
        layout_side = int(rng.choice([-1, 1]))
        pickup_side = -layout_side
    add_occluders(rng, room, int(rng.integers(0, 3 if room.area > 150.0 else 2)))
    layout_area, plans = _need(place_layout(rng, room, plans, clear, [], layout_side), "layout area")
    enclosure = None
    if reserved:
        walled = next(iter(reserved))
        enclosure = plans[walled].box.grown(clear.robot_at_table_end + 0.15 + 0.5 * LOW_WALL_THICKNESS,
                                            _ENCLOSURE_SIDE)
        enclose(room, enclosure)
        walls = room.wall_boxes()[-4:]
        if any(p.box.grown(0.1).overlaps(w) for k, p in enumerate(plans) if k != walled for w in walls):
            raise _NoFit("walls round a slot")
    keep_out = [layout_area.grown(AREA_GAP)]
    table_area, table_boxes = _need(place_pickup(rng, room, "table", d.tables, clear, keep_out, pickup_side),
                                    "table pickup area")
    keep_out.append(table_area.grown(AREA_GAP))
    chair_area, chair_boxes = _need(place_pickup(rng, room, "chair", d.chairs, clear, keep_out, pickup_side),
                                    "chair pickup area")
    furniture = table_boxes + chair_boxes
    slot_boxes = [p.box for p in plans] + ([enclosure] if enclosure is not None else [])
    areas = [layout_area, table_area, chair_area]
    start = _need(robot_start(rng, room, furniture + slot_boxes, areas, pickup_side), "robot start")
    operator = _need(cocarrier_start(rng, room, table_area, furniture + slot_boxes, start), "co-carrier start")
    crowd = _need(walkers(rng, room, d.walkers, furniture + slot_boxes, start, [operator[:2]]), "walkers")
    expected = _unreachable_slots(plans, d, reserved)
    parts = (seed, o, d, room, plans, areas, table_boxes, chair_boxes, start, operator, crowd, expected)
    try:  # the loader's geometry checks are stricter in places than the stages' own
        scenario = scenario_from_dict(_mapping(*parts, []), source=f"generated scenario (seed {seed})")
    except ScenarioError:
        raise _NoFit("the scenario checks") from None
    missing = unreachable(scenario, cfg)
    if missing != expected:
        raise _NoFit("reachability")
    points = coverage_points(scenario)

    def mount_ok(xy: np.ndarray) -> bool:
        return room.contains(xy) and room.clearance(xy) >= 0.1

    cams, report = _need(place_cameras(list(scenario.walls), points, mount_ok), "cameras")
    text = dump(_mapping(*parts, cams), _header(seed, o, d, room, len(cams), expected))
    final = scenario_from_dict(yaml.safe_load(text), source=f"generated scenario (seed {seed})")
    return GeneratedScenario(seed, text, final, report, attempt, _summary(d, room, len(cams)))


def _slot_ids(plans: list[SlotPlan]) -> list[str]:
    """``slot_t1``... for the table slots (first), ``slot_c1``... for the chair slots."""
    n = {"table": 0, "chair": 0}
    out = []
    for p in plans:
        n[p.cls] += 1
        out.append(f"slot_{p.cls[0]}{n[p.cls]}")
    return out


def _unreachable_slots(plans: list[SlotPlan], d: _Draw, reserved: frozenset[int]) -> list[str]:
    ids = _slot_ids(plans)
    if d.unreachable == "narrow_gap":
        return ids
    return [ids[k] for k in sorted(reserved)]


def _pose(box: Box) -> list[float]:
    return [round(box.x, 3), round(box.y, 3), round(box.yaw, 4)]


def _polygon(box: Box) -> list[list[float]]:
    return [[round(float(x), 3), round(float(y), 3)] for x, y in box.corners()]


def _mapping(seed: int, o: GeneratorOptions, d: _Draw, room: Room, plans: list[SlotPlan], areas: list[Box],
             table_boxes: list[Box], chair_boxes: list[Box], start: tuple[float, float, float],
             operator: tuple[float, float, float], crowd: list[Walker], unreachable_ids: list[str],
             cams: list[PlacedCamera]) -> dict[str, Any]:
    """The scenario file's content (docs/scenarios.md)."""
    generator: dict[str, Any] = {"seed": seed, "command": o.command(seed), "shape": d.shape,
                                 "arrangement": d.arrangement}
    if d.unreachable is not None:
        generator["unreachable"] = {"kind": d.unreachable, "slots": unreachable_ids}
    occluders: list[Any] = []
    for wall in room.interior:
        seg = [list(wall.start), list(wall.end)]
        same = (wall.thickness, wall.height) == (DEFAULT_WALL_THICKNESS, DEFAULT_WALL_HEIGHT)
        occluders.append(seg if same else {"segment": seg, "thickness": wall.thickness, "height": wall.height})
    room_data: dict[str, Any] = {"thickness": DEFAULT_WALL_THICKNESS, "height": DEFAULT_WALL_HEIGHT,
                                 "walls": [[list(a), list(b)] for a, b in room.outer_segments()]}
    if occluders:
        room_data["occluders"] = occluders
    params: dict[str, Any] = {"slot_choice": d.slot_choice}
    if d.subject != "default":
        params = {"subject": d.subject, **params}
    people: list[dict[str, Any]] = [{"id": "operator", "role": "co-carrier", "start": list(operator),
                                     "params": params}]
    for k, w in enumerate(crowd):
        entry: dict[str, Any] = {"id": f"walker_{k + 1}", "start": list(w.start), "start_time": w.start_time,
                                 "loop": w.loop}
        if w.turn_back:
            entry["turn_back"] = True
        entry["waypoints"] = [{"xy": list(wp.xy), "speed": wp.speed, **({"wait_s": wp.wait_s} if wp.wait_s else {}),
                               **({} if wp.stop else {"stop": False})} for wp in w.waypoints]
        people.append(entry)
    layout_area, table_area, chair_area = areas
    return {
        "name": f"generated_{seed}",
        "seed": seed,
        "limits": {"time_s": min(3600, max(600, 300 + 240 * d.slots + 150 * d.chairs))},
        "generator": generator,
        "room": room_data,
        "cameras": [{"name": c.name, "position": list(c.position), "look_at": list(c.look_at),
                     "fov": CAMERA_FOV, "width": CAMERA_SIZE[0], "height": CAMERA_SIZE[1]} for c in cams],
        "robot": {"model": o.robot, "start": list(start)},
        "furniture": ([{"id": f"table_{k + 1}", "class": "table", "pose": _pose(b)} for k, b in enumerate(table_boxes)]
                      + [{"id": f"chair_{k + 1}", "class": "chair", "pose": _pose(b)}
                         for k, b in enumerate(chair_boxes)]),
        "areas": {"table_pickup": _polygon(table_area), "chair_pickup": _polygon(chair_area),
                  "layout": _polygon(layout_area)},
        "slots": [{"id": sid, "class": p.cls, "pose": _pose(p.box)} for sid, p in zip(_slot_ids(plans), plans,
                                                                                       strict=True)],
        "people": people,
    }


def _summary(d: _Draw, room: Room, cameras: int) -> str:
    w, h = room.size
    shape = "rectangular" if d.shape == "rect" else "L-shaped"
    extra = d.tables - d.slots
    walls = len(room.interior)
    return (f"{shape} room {w:g} x {h:g} m ({room.area:.0f} m^2, {walls} interior wall{'s' * (walls != 1)}); "
            f"{d.tables} table{'s' * (d.tables != 1)} ({d.slots} with a slot, {extra} extra), "
            f"{d.chairs} chair{'s' * (d.chairs != 1)}, slots: {d.arrangement}; {d.walkers} "
            f"walker{'s' * (d.walkers != 1)}; co-carrier: {d.subject}, slot_choice {d.slot_choice}; "
            f"{cameras} cameras")


def _header(seed: int, o: GeneratorOptions, d: _Draw, room: Room, cameras: int,
            unreachable_ids: list[str]) -> list[str]:
    """The file's comment lines: how to make it again, what it holds, what is unreachable."""
    lines = [f"Generated by: {o.command(seed)}",
             "(the schema: docs/scenarios.md; how rooms are generated: its section \"Generated scenarios\")."]
    text = _summary(d, room, cameras)
    while len(text) > 96:
        cut = text.rfind(" ", 0, 96)
        lines.append(text[:cut])
        text = text[cut + 1:]
    lines.append(text)
    if d.unreachable == "walled_slot":
        lines.append(f"Unreachable on purpose: {', '.join(unreachable_ids)} (walled_slot: low walls round it).")
    elif d.unreachable == "narrow_gap":
        lines.append(f"Unreachable on purpose: every slot ({d.unreachable}: the layout area lies behind a "
                     f"{room.partition.gap if room.partition else 0:g} m gap, narrower than the robot).")
    return lines
