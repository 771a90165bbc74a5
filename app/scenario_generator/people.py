"""Who is in a generated room: the robot's start, the co-carrier and the scripted walkers.

The robot starts on free floor outside the areas; the co-carrier 0.8-2.5 m outside the table
pickup area. A walker has 2-5 waypoints on free floor (:data:`WAYPOINT_CLEARANCE` from walls,
furniture and slots; on the robot's side of a partition), at least 2 m apart, walks each leg at
0.8-2.5 m/s (a walk to a run), stops and waits 0-4 s at some waypoints and walks through others,
starts 0-20 s into the run, loops in 7 walkers of 10 and turns back at its last waypoint in 3 of
10. People route their walks round walls and furniture (:mod:`anticipate.sim.crowd`), so a leg
may cross a lane, an area or a slot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from anticipate.app.scenario_generator.room import Room
from anticipate.app.scenario_generator.shapes import Box, distance_to_boxes
from anticipate.scenario_specs import PERSON_RADIUS, PERSON_SPEED_RANGE

__all__ = ["WAYPOINT_CLEARANCE", "Waypoint", "Walker", "free_point", "robot_start", "cocarrier_start", "walkers"]

WAYPOINT_CLEARANCE = 0.6
"""A walker's start and waypoints keep this from walls, furniture and slots (body radius 0.25 m
and room to stand), m."""

_WAIT_CHOICES = (0.0, 0.0, 1.0, 2.0, 4.0)
"""Waits at a waypoint, s (none at most)."""


@dataclass(frozen=True)
class Waypoint:
    """A waypoint as the schema has it (``stop`` False: walked through, no wait)."""

    xy: tuple[float, float]
    speed: float
    wait_s: float
    stop: bool = True


@dataclass(frozen=True)
class Walker:
    """A scripted person as the schema has it."""

    start: tuple[float, float, float]
    start_time: float
    loop: bool
    turn_back: bool
    waypoints: tuple[Waypoint, ...]


def free_point(rng: np.random.Generator, room: Room, obstacles: list[Box], wall_gap: float, gap: float,
               region: Box | None = None, side: int | None = None,
               avoid: Sequence[tuple[float, float, float]] = (),
               tries: int = 400) -> np.ndarray | None:
    """A point ``wall_gap`` from walls and ``gap`` from ``obstacles``, in ``region`` (default: the
    room), on ``side`` of the partition, ``r`` from each ``(x, y, r)`` of ``avoid``."""
    lo, hi = room.outline.min(axis=0), room.outline.max(axis=0)
    for _ in range(tries):
        if region is not None:
            p = region.point(float(rng.uniform(-0.5, 0.5)) * region.length,
                             float(rng.uniform(-0.5, 0.5)) * region.width)
        else:
            p = np.array([rng.uniform(lo[0], hi[0]), rng.uniform(lo[1], hi[1])])
        p = np.round(p, 2)
        if not room.contains(p) or room.clearance(p) < wall_gap or distance_to_boxes(p, obstacles) < gap:
            continue
        if side is not None and room.partition is not None and room.partition.side_of_point(p) != side:
            continue
        if any(math.dist(p, (x, y)) < r for x, y, r in avoid):
            continue
        return p
    return None


def robot_start(rng: np.random.Generator, room: Room, furniture: list[Box], areas: list[Box],
                side: int | None) -> tuple[float, float, float] | None:
    """Free floor 0.8 m from walls and furniture, outside the areas, at any yaw."""
    p = free_point(rng, room, furniture + [a.grown(0.3) for a in areas], 0.8, 0.8, side=side)
    if p is None:
        return None
    return (float(p[0]), float(p[1]), round(float(rng.uniform(-math.pi, math.pi)), 4))


def cocarrier_start(rng: np.random.Generator, room: Room, pickup: Box, furniture: list[Box],
                    robot: tuple[float, float, float]) -> tuple[float, float, float] | None:
    """0.8-2.5 m outside the table pickup area, facing its centre."""
    for _ in range(200):
        p = free_point(rng, room, furniture, 0.5, 0.6, region=pickup.grown(2.5),
                       avoid=[(robot[0], robot[1], 1.2)], tries=20)
        if p is not None and not pickup.grown(0.8).contains(p):
            yaw = math.atan2(pickup.y - p[1], pickup.x - p[0])
            return (float(p[0]), float(p[1]), round(yaw, 4))
    return None


def walkers(rng: np.random.Generator, room: Room, count: int, obstacles: list[Box],
            robot: tuple[float, float, float], others: list[tuple[float, float]]) -> list[Walker] | None:
    """``count`` scripted walkers on the robot's side of a partition (None when one cannot be placed)."""
    out: list[Walker] = []
    starts = [(robot[0], robot[1], 1.0)] + [(x, y, 0.8) for x, y in others]
    side = room.partition.side_of_point(robot) if room.partition is not None else None
    for _ in range(count):
        walker = _walker(rng, room, obstacles, starts, side)
        if walker is None:
            return None
        out.append(walker)
        starts.append((walker.start[0], walker.start[1], 2.0 * PERSON_RADIUS + 0.3))
    return out


def _walker(rng: np.random.Generator, room: Room, obstacles: list[Box],
            starts: list[tuple[float, float, float]], side: int | None) -> Walker | None:
    gap = WAYPOINT_CLEARANCE
    for _ in range(30):
        start = free_point(rng, room, obstacles, gap, gap, side=side, avoid=starts, tries=100)
        if start is None:
            continue
        points = [start]
        for _ in range(int(rng.integers(2, 6))):
            q = free_point(rng, room, obstacles, gap, gap, side=side,
                           avoid=[(float(points[-1][0]), float(points[-1][1]), 2.0)], tries=100)
            if q is not None:
                points.append(q)
        if len(points) < 3:
            continue
        loop = bool(rng.uniform() < 0.7)
        turn_back = bool(rng.uniform() < 0.3)
        lo, hi = PERSON_SPEED_RANGE
        wps = []
        for k, q in enumerate(points[1:]):
            last = k == len(points) - 2
            stop = last or bool(rng.uniform() < 0.6)
            wps.append(Waypoint((float(q[0]), float(q[1])), round(float(rng.uniform(lo, hi)), 1),
                                float(rng.choice(_WAIT_CHOICES)) if stop else 0.0, stop))
        heading = math.atan2(points[1][1] - start[1], points[1][0] - start[0])
        return Walker((float(start[0]), float(start[1]), round(heading, 4)),
                      round(float(rng.uniform(0.0, 20.0)), 1), loop, turn_back, tuple(wps))
    return None
