"""The people's crowd: routes over the static map and local avoidance for every walking person.

:class:`Crowd` is a world step hook (:attr:`AvoidanceParams.rate` times a simulated second) that
the world starts with its people. At every update, for each person whose walk heads for a target
(:meth:`~anticipate.sim.walking.WalkController.target`: a goal or a waypoint; not while it stands,
waits, turns or moves under a velocity command, as a co-carrier carrying a table does):

1. **Route** (:func:`anticipate.sim.walk_planning.plan_walk`): a shortest path round the walls,
   occluders, furniture and boxes put in at run time, each grown by
   :attr:`~AvoidanceParams.clearance` (where that leaves no way, by the narrower
   :attr:`~AvoidanceParams.door_clearance`: through a door), planned for every new target and
   planned again when the route in hand runs into furniture that moved, and when the walk is
   blocked (no :attr:`~AvoidanceParams.stall_progress` along it for
   :attr:`~AvoidanceParams.stall_time`): then, for :attr:`~AvoidanceParams.blocked_time`, also
   round the robot and the people who stand still. A person's route is checked at most every
   :attr:`~AvoidanceParams.replan_interval` (but for a new target or a block).
2. **Steering** (:mod:`anticipate.sim.social_force`): the social force of the other people, the
   robot (unless the scenario's person has ``avoid_robot: false``; kept at
   :attr:`~AvoidanceParams.robot_margin` beyond its footprint, the co-carrier at
   :attr:`~AvoidanceParams.partner_margin`), the furniture and the walls
   near it, and the contact guard against all of them (moving furniture and agents with their
   velocity), handed to the person's walking controller.

The furniture a person grips is no obstacle of theirs. Everything is read from ground truth: the
simulated people are the world and may know where things stand.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p

from anticipate.sim.social_force import AvoidanceParams, Rect, rect, steering
from anticipate.sim.walk_planning import plan_walk, rectangle_distances, segments_clear

__all__ = ["Crowd"]

_HAIR = 0.02
"""A route is checked with a rectangle grown no further than the person's distance to it less
this, m (a person passing a table's corner node is not inside its own check)."""


@dataclass
class _Walk:
    """What the crowd keeps of one person's walk."""

    leg: int = -1
    checked_at: float = -math.inf
    best: float = math.inf
    best_time: float = 0.0
    blocked_until: float = -math.inf
    replans: int = 0
    blocks: int = 0


class Crowd:
    """Routes and avoidance of the world's people (module docstring).

    Args:
        world: The :class:`~anticipate.sim.world.SimWorld` (its people, walls, furniture, robot).
        params: The model's constants (None: the defaults).
        attach: Register :meth:`update` as a world step hook.
    """

    def __init__(self, world: Any, params: AvoidanceParams | None = None, attach: bool = True) -> None:
        self.world = world
        self.params = params or AvoidanceParams()
        self._wall_boxes = np.array([[*w.pose, w.length + w.thickness, w.thickness]
                                     for w in world.scenario.walls], dtype=float).reshape(-1, 5)
        self._wall_rects: list[tuple[Rect, float, float]] = [(rect(*b), 0.0, 0.0) for b in self._wall_boxes]
        self._avoid_robot = {s.person_id: s.avoid_robot for s in world.scenario.people}
        self._partners = {s.person_id for s in world.scenario.people if s.role == "co-carrier"}
        self._walks: dict[str, _Walk] = {}
        self._boxes: dict[int, np.ndarray] = {}     # static boxes put in at run time
        self._prev: np.ndarray | None = None        # furniture boxes at the last update
        self._robot_prev: np.ndarray | None = None
        self._last: float | None = None
        if attach:
            world.add_step_hook(self.update, rate=self.params.rate)

    # ---- the world as the people see it --------------------------------------------------------
    def _furniture(self, dt: float) -> tuple[list[int], np.ndarray, np.ndarray]:
        """Bodies, boxes ``(M, 5)`` and velocities ``(M, 2)`` of the furniture now."""
        world = self.world
        bodies = list(world.object_bodies.values())
        boxes = np.zeros((len(bodies), 5))
        for k, (oid, body) in enumerate(world.object_bodies.items()):
            (x, y, _), (qx, qy, qz, qw) = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
            size = world.object_specs[oid].size
            yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
            boxes[k] = (x, y, yaw, size[0], size[1])
        prev = self._prev
        vel = np.zeros((len(bodies), 2))
        if prev is not None and prev.shape == boxes.shape and dt > 0.0:
            vel = (boxes[:, :2] - prev[:, :2]) / dt
        self._prev = boxes
        return bodies, boxes, vel

    def _extra_boxes(self) -> np.ndarray:
        """Boxes ``(K, 5)`` of the static bodies the world put in at run time."""
        world = self.world
        for body in getattr(world, "extra_bodies", {}).values():
            if body not in self._boxes:
                shape = p.getCollisionShapeData(body, -1, physicsClientId=world.client)[0]
                pos, orn = p.getBasePositionAndOrientation(body, physicsClientId=world.client)
                yaw = p.getEulerFromQuaternion(orn)[2]
                self._boxes[body] = np.array([pos[0], pos[1], yaw, shape[3][0], shape[3][1]])
        return np.array(list(self._boxes.values()), dtype=float).reshape(-1, 5)

    def _robot(self, dt: float) -> tuple[float, float, float, float, float] | None:
        """The robot as an agent ``(x, y, vx, vy, radius)`` (its footprint, no margin), None
        without one."""
        pose = self.world.robot_pose()
        if pose is None:
            return None
        pose = np.asarray(pose, dtype=float)
        prev = self._robot_prev if self._robot_prev is not None else pose
        self._robot_prev = pose
        v = (pose[:2] - prev[:2]) / dt if dt > 0.0 else np.zeros(2)
        radius = float(self.world.scenario.robot.radius)
        return float(pose[0]), float(pose[1]), float(v[0]), float(v[1]), radius

    # ---- the update ----------------------------------------------------------------------------
    def update(self, dt: float) -> None:
        """Plans and steers every walking person (a world step hook; ``dt`` since the last call)."""
        world = self.world
        now = float(world.time)
        h = 0.0 if self._last is None else now - self._last
        self._last = now
        bodies, furniture, furniture_v = self._furniture(h)
        extra = self._extra_boxes()
        statics = np.vstack([self._wall_boxes, extra])
        static_rects = self._wall_rects + [(rect(*b), 0.0, 0.0) for b in extra]
        moving = [(rect(*b), float(v[0]), float(v[1])) for b, v in zip(furniture, furniture_v, strict=True)]
        robot = self._robot(h)
        people = list(world.people.items())
        agents = {}
        for pid, person in people:
            x, y, _ = person.pose()
            v = person.velocity()
            agents[pid] = (float(x), float(y), float(v[0]), float(v[1]), float(person.params.radius))
        for pid, person in people:
            walk = person.walk
            target = walk.target()
            if target is None:
                continue
            leg, gx, gy, _ = target
            state = self._walks.setdefault(pid, _Walk())
            held = person.gripped_body
            keep = np.array([body != held for body in bodies], dtype=bool)
            boxes = np.vstack([statics, furniture[keep]])
            me = agents[pid]
            others = [a for q, a in agents.items() if q != pid]
            if robot is not None and self._avoid_robot.get(pid, True):
                margin = self.params.partner_margin if pid in self._partners else self.params.robot_margin
                others.append((*robot[:4], robot[4] + margin))
            self._route(state, walk, leg, (gx, gy), me, boxes, others, now)
            rects = static_rects + [r for r, k in zip(moving, keep, strict=True) if k]
            ex, ey, s0 = walk.preferred
            dvx, dvy, half_planes = steering(me[0], me[1], ex, ey, s0, me[4], others, rects, self.params)
            walk.set_steering(leg, (dvx, dvy), half_planes, self.params)

    def _route(self, state: _Walk, walk: Any, leg: int, target: tuple[float, float],
               me: tuple[float, float, float, float, float], boxes: np.ndarray,
               others: list[tuple[float, float, float, float, float]], now: float) -> None:
        """Plans the walk's route when it has none for its target, when the one in hand runs into
        something, or when it is blocked (module docstring)."""
        P = self.params
        here = np.array(me[:2])
        points = [*walk.route, target]
        left = float(np.hypot(*(np.asarray(points[0]) - here))) + sum(
            math.hypot(b[0] - a[0], b[1] - a[1]) for a, b in zip(points[:-1], points[1:], strict=True))
        new = leg != state.leg
        if new:
            state.leg = leg
            state.best, state.best_time = left, now
        elif left < state.best - P.stall_progress:
            state.best, state.best_time = left, now
        blocked = not new and now - state.best_time >= P.stall_time
        if blocked:
            state.blocked_until = now + P.blocked_time
            state.best, state.best_time = left, now
            state.blocks += 1
        if not (new or blocked) and now - state.checked_at < P.replan_interval:
            return
        state.checked_at = now
        if now < state.blocked_until:
            standing = [a for a in others if math.hypot(a[2], a[3]) < P.standing_speed]
            boxes = np.vstack([boxes] + [np.array([[a[0], a[1], 0.0, 2.0 * a[4], 2.0 * a[4]]])
                                         for a in standing])
        if not (new or blocked) and self._clear(here, points, boxes, target):
            return
        route = plan_walk(here, target, boxes, P.clearance)
        if len(route) == 1 and not self._clear(here, [target], boxes, target, P.clearance):
            route = plan_walk(here, target, boxes, P.door_clearance)   # no way at full clearance
        state.replans += 1
        walk.set_route(leg, route[:-1])

    def _clear(self, here: np.ndarray, points: list[tuple[float, float]], boxes: np.ndarray,
               target: tuple[float, float], clearance: float | None = None) -> bool:
        """Whether the route from ``here`` through ``points`` keeps clear of ``boxes`` grown by
        ``clearance`` (None: three quarters of the route's; less where ``here`` or the target is
        nearer)."""
        if len(boxes) == 0:
            return True
        if clearance is None:
            clearance = 0.75 * self.params.clearance
        ends = np.asarray(points, dtype=float)
        starts = np.vstack([here, ends[:-1]])
        near = rectangle_distances(np.stack([here, np.asarray(target, dtype=float)]), boxes).min(axis=0)
        grow = np.minimum(clearance, np.maximum(near - _HAIR, 0.0))
        return bool(segments_clear(starts, ends, boxes, grow).all())

    def stats(self) -> dict[str, dict[str, int]]:
        """Per person: how often its route was planned and how often it was blocked."""
        return {pid: {"replans": w.replans, "blocks": w.blocks} for pid, w in self._walks.items()}
