"""The target layout of a generated room: table slots in an arrangement, chair slots at them.

Arrangements (:data:`~anticipate.scenario_specs.GENERATED_ARRANGEMENTS`), built in the layout's
own frame and then turned to any yaw and placed in the room:

* ``rows``: one to three rows of tables side by side (the ``lab``'s two rows);
* ``U``: a line of tables end to end with a line at each of its ends, turned 90 degrees;
* ``L``: a line of tables end to end and one line turned 90 degrees at one end;
* ``facing``: pairs of tables side by side, long sides facing, the pairs one behind the other;
* ``arbitrary``: tables anywhere at any yaw.

Every table slot may be at its yaw or yaw + pi (the same table). Gaps are the clearances of
:class:`~anticipate.app.scenario_generator.furniture.Clearances` plus up to 0.6 m drawn per room;
:func:`slots_clear` checks every pair. Chair slots face a table's side; the layout area is the
slots' bounding rectangle (in the arrangement's frame) grown by :data:`LAYOUT_MARGIN`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from anticipate.app.scenario_generator.furniture import (
    CHAIR_TABLE_GAP,
    Clearances,
    chair_back_zone,
    chair_box,
    table_box,
)
from anticipate.app.scenario_generator.room import Room
from anticipate.app.scenario_generator.shapes import Box
from anticipate.furniture import CHAIR_SIZE, TABLE_SIZE

__all__ = ["LAYOUT_MARGIN", "SlotPlan", "arrange_tables", "attach_chairs", "slots_clear", "slot_fits_room",
           "extent", "place_layout"]

LAYOUT_MARGIN = 0.6
"""The layout area reaches this far beyond the slots' footprints, m."""

_L, _W = TABLE_SIZE[0], TABLE_SIZE[1]
_TWO_PI = 2.0 * math.pi


@dataclass(frozen=True)
class SlotPlan:
    """A slot being planned: its class, footprint and, for a chair, the index of its table."""

    cls: str
    box: Box
    table: int | None = None


def arrange_tables(rng: np.random.Generator, kind: str, count: int, clear: Clearances) -> list[Box]:
    """``count`` table footprints in arrangement ``kind``, centred near the origin of their frame."""
    if kind == "arbitrary":
        return _arbitrary(rng, count, clear)
    for scale in (1.0, 1.1, 1.25, 1.45, 1.7):
        tables = _structured(rng, kind, count, clear, scale)
        flipped = [Box(t.x, t.y, (t.yaw + (math.pi if rng.uniform() < 0.5 else 0.0)) % _TWO_PI, _L, _W)
                   for t in tables]
        if slots_clear([SlotPlan("table", t) for t in flipped], clear):
            return flipped
    return _arbitrary(rng, count, clear)


def _structured(rng: np.random.Generator, kind: str, n: int, clear: Clearances, scale: float) -> list[Box]:
    side = (_W + clear.table_side + float(rng.uniform(0.0, 0.6))) * scale   # centre to centre, side by side
    end = (_L + clear.table_end + float(rng.uniform(0.0, 0.6))) * scale     # centre to centre, end to end
    corner = (clear.table_end + float(rng.uniform(0.0, 0.6))) * scale       # a line's end to the next line
    half_pi = 0.5 * math.pi
    if kind == "rows":
        rows = int(rng.integers(1, min(3, n) + 1))
        counts = [n // rows + (1 if k < n % rows else 0) for k in range(rows)]
        return [table_box((j - 0.5 * (c - 1)) * side, (k - 0.5 * (rows - 1)) * end, half_pi)
                for k, c in enumerate(counts) for j in range(c)]
    if kind == "facing":
        gap = (clear.table_side + float(rng.uniform(0.0, 0.4))) * scale
        pairs = (n + 1) // 2
        out = []
        for k in range(n):
            pair, which = divmod(k, 2)
            x = (0.5 * (_W + gap)) * (-1 if which == 0 else 1)
            out.append(table_box(x, (pair - 0.5 * (pairs - 1)) * end, half_pi))
        return out
    if kind == "U" and n < 3 or kind == "L" and n < 2:
        kind = "L" if n >= 2 else "rows"
        return _structured(rng, kind, n, clear, scale)
    arms = [(n - 1) // 2, (n - 1) // 2] if kind == "U" else [n - (n + 1) // 2]
    base = n - sum(arms)
    out = [table_box((j - 0.5 * (base - 1)) * end, 0.0, 0.0) for j in range(base)]
    reach = 0.5 * (base - 1) * end + 0.5 * _L            # the base line's end
    for arm, sign in zip(arms, (1, -1), strict=False):
        x = sign * (reach + corner + 0.5 * _W)
        out += [table_box(x, 0.5 * _L - 0.5 * _W + k * end, half_pi) for k in range(arm)]
    return out


def _arbitrary(rng: np.random.Generator, n: int, clear: Clearances) -> list[Box]:
    radius = 1.5 + 1.6 * math.sqrt(n)
    plans: list[SlotPlan] = []
    while len(plans) < n:
        for _ in range(300):
            r, a = radius * math.sqrt(float(rng.uniform())), float(rng.uniform(0.0, _TWO_PI))
            t = table_box(round(r * math.cos(a), 3), round(r * math.sin(a), 3),
                          round(float(rng.uniform(0.0, _TWO_PI)), 4))
            if slots_clear(plans + [SlotPlan("table", t)], clear):
                plans.append(SlotPlan("table", t))
                break
        else:
            radius *= 1.2
    return [p.box for p in plans]


def attach_chairs(rng: np.random.Generator, tables: list[Box], count: int, clear: Clearances,
                  reserved: frozenset[int] = frozenset(), tries: int = 12) -> list[SlotPlan] | None:
    """The table slots and ``count`` chair slots at their sides (not at ``reserved`` tables),
    each facing its table; None when they do not fit."""
    plans = [SlotPlan("table", t) for t in tables]
    sides = [(t, s) for t in range(len(tables)) if t not in reserved for s in (1, -1)]
    if count == 0:
        return plans
    if not sides:
        return None
    offset = 0.5 * _L - 0.5 * CHAIR_SIZE[1] - 0.05   # two chairs at a side: near its ends
    for attempt in range(tries):
        order = [sides[i] for i in rng.permutation(len(sides))]
        pairs_first = count > len(sides) or attempt % 2 == 1  # two chairs a side, or one in its middle
        offsets = (-offset, offset, 0.0) if pairs_first else (0.0, -offset, offset)
        candidates = [(t, s, o) for t, s in order for o in offsets]
        chairs: list[SlotPlan] = []
        for t, s, o in candidates:
            if len(chairs) == count:
                break
            table = tables[t]
            xy = table.point(o, s * (0.5 * _W + CHAIR_TABLE_GAP + 0.5 * CHAIR_SIZE[0]))
            yaw = (table.yaw - s * 0.5 * math.pi) % _TWO_PI
            chair = SlotPlan("chair", chair_box(float(xy[0]), float(xy[1]), yaw), t)
            if slots_clear(plans + chairs + [chair], clear):
                chairs.append(chair)
        if len(chairs) == count:
            return plans + chairs
    return None


def slots_clear(plans: list[SlotPlan], clear: Clearances) -> bool:
    """Whether every pair of slots keeps its clearances (a chair at its own table's side only)."""
    for i, a in enumerate(plans):
        if a.cls == "table":
            zone = a.box.grown(clear.table_end, clear.table_side)
            ends = a.box.grown(clear.table_end, 0.0)  # with the table itself
            if any(b.box.overlaps(ends if b.cls == "chair" and b.table == i else zone)
                   for j, b in enumerate(plans) if j != i):
                return False
            continue
        back = chair_back_zone(a.box, clear.chair_back)
        for j, b in enumerate(plans):
            if j != i and (b.box.overlaps(back) or b.cls == "chair" and b.box.overlaps(a.box.grown(0.05))):
                return False
    return True


def slot_fits_room(plan: SlotPlan, room: Room, clear: Clearances) -> bool:
    """Whether a slot and the floor it keeps free lie in the room clear of every wall."""
    if plan.cls == "table":
        return room.fits(plan.box.grown(clear.table_end_wall, clear.table_side_wall))
    return room.fits(plan.box, 0.3) and room.fits(chair_back_zone(plan.box, clear.chair_back))


def extent(plans: list[SlotPlan]) -> tuple[float, float]:
    """Longer and shorter side of the layout area of ``plans`` (in their frame), m."""
    corners = np.vstack([p.box.corners() for p in plans])
    sides = corners.max(axis=0) - corners.min(axis=0) + 2.0 * LAYOUT_MARGIN
    return float(sides.max()), float(sides.min())


def place_layout(rng: np.random.Generator, room: Room, plans: list[SlotPlan], clear: Clearances,
                 keep_out: list[Box], side: int | None = None,
                 tries: int = 300) -> tuple[Box, list[SlotPlan]] | None:
    """The layout area and the slots turned to a yaw (a multiple of 90 degrees in half of the
    rooms, any yaw in the others) and placed in the room clear of walls and ``keep_out``, on
    ``side`` of the partition when there is one; None when it does not fit."""
    corners = np.vstack([p.box.corners() for p in plans])
    lo, hi = corners.min(axis=0) - LAYOUT_MARGIN, corners.max(axis=0) + LAYOUT_MARGIN
    area_local = Box(0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), 0.0, hi[0] - lo[0], hi[1] - lo[1])
    r_lo, r_hi = room.outline.min(axis=0), room.outline.max(axis=0)
    for _ in range(tries):
        psi = (0.5 * math.pi * int(rng.integers(4)) if rng.uniform() < 0.5
               else float(rng.uniform(0.0, _TWO_PI)))
        tx, ty = float(rng.uniform(r_lo[0], r_hi[0])), float(rng.uniform(r_lo[1], r_hi[1]))
        area = _moved(area_local, psi, tx, ty, 2)
        if not room.fits(area, 0.3) or any(area.overlaps(k) for k in keep_out):
            continue
        if side is not None and room.partition is not None and room.partition.side(area) != side:
            continue
        placed = [SlotPlan(p.cls, _moved(p.box, psi, tx, ty, 3), p.table) for p in plans]
        if all(slot_fits_room(p, room, clear) for p in placed) and slots_clear(placed, clear):
            return area, placed
    return None


def _moved(box: Box, psi: float, tx: float, ty: float, digits: int) -> Box:
    """``box`` turned by ``psi`` about the frame's origin, moved by ``(tx, ty)``, rounded."""
    c, s = math.cos(psi), math.sin(psi)
    x, y = tx + c * box.x - s * box.y, ty + s * box.x + c * box.y
    return Box(round(x, digits), round(y, digits), round((box.yaw + psi) % _TWO_PI, 4), box.length, box.width)
