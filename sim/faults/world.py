"""World faults: something changes in the simulated world that the robot did not expect.

- :func:`free_spot` / :func:`spot_ahead`: a place on the floor clear of walls, furniture, people and
  the robot, reachable in a straight line from the robot (ground truth: the simulator picks where
  the fault happens);
- :func:`laser_sees`: whether the robot's laser sees a box (a beam ends on it);
- :class:`StraightWalker`: a person walking straight at the robot (re-aimed at its true position,
  never round it) at a set speed, who stops :data:`STOP_CLEARANCE` short of it (a person does not
  walk into a machine; a contact is then the robot's doing) or where something blocks its way
  (:data:`BLOCKED_TIME`), waits, and walks off;
- a box in the robot's way is :meth:`anticipate.sim.world.SimWorld.add_static_box` (not in the
  static map), a grasp slip :meth:`anticipate.sim.grippers.Grippers.slip` (the path a real slip
  takes), the co-carrier letting go :meth:`anticipate.sim.cocarrier.CoCarrier.let_go`.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.geometry import inverse_transform_points, transform_points, wrap_angle
from anticipate.scene import StaticMap

__all__ = ["STOP_CLEARANCE", "WALKING_SPEED", "BLOCKED_TIME", "free_spot", "spot_ahead", "laser_sees", "StraightWalker"]

STOP_CLEARANCE = 0.5
"""A walker stops this far (robot footprint to its nearest keypoint) from the robot, m."""
WALKING_SPEED = 0.3
"""A walker faster than this walks at the robot (its closest approach then is the one that counts
for the robot's stop), m/s."""
BLOCKED_TIME = 1.5
"""A walker that made no 5 cm of progress toward the robot for this long (furniture or another
person in the way) stops there, s."""

_WALKER_RATE = 60.0
"""Policy ticks of a walker per simulated second."""


def free_spot(lab, xy: ArrayLike, radius: float, static_map: StaticMap | None = None,
              person_margin: float = 1.0) -> bool:
    """``xy`` is clear by ``radius`` of walls (the static map), furniture and the robot, by
    ``radius + person_margin`` of people, and the straight line from the robot to it crosses no
    wall and passes no furniture closer than ``radius`` (ground truth; a piece of furniture is
    the circle round its footprint)."""
    world = lab.world
    grid = static_map if static_map is not None else world.static_map()
    p = np.asarray(xy, dtype=float)[:2]
    ring = [p + radius * np.array([math.cos(a), math.sin(a)]) for a in np.linspace(0, 2 * math.pi, 12, endpoint=False)]
    if any(grid.is_occupied(q) for q in [p, *ring]):
        return False
    robot_xy = np.asarray(lab.robot.ground_truth_pose()[:2], dtype=float)
    n = max(2, int(math.dist(robot_xy, p) / (0.5 * grid.resolution)))
    if any(grid.is_occupied(robot_xy + (p - robot_xy) * k / n) for k in range(n + 1)):
        return False
    if math.dist(robot_xy, p) < radius + lab.robot.footprint_radius + 0.3:
        return False
    for oid, spec in world.object_specs.items():
        half = 0.5 * math.hypot(spec.size[0], spec.size[1])
        if _segment_distance(world.object_pose(oid)[:2], robot_xy, p) < radius + half:
            return False
    return all(math.dist(person.root()[:2], p) >= radius + person_margin for person in world.people.values())


def _segment_distance(q, a, b) -> float:
    """Distance from point ``q`` to the segment ``a``-``b``."""
    q, a, b = (np.asarray(v, dtype=float)[:2] for v in (q, a, b))
    d = b - a
    t = 0.0 if not d.any() else float(np.clip((q - a) @ d / (d @ d), 0.0, 1.0))
    return float(np.hypot(*(q - a - t * d)))


def spot_ahead(lab, distance: float, radius: float, static_map: StaticMap | None = None,
               nearest: float | None = None) -> np.ndarray | None:
    """The point ``distance`` ahead of the robot along the way it moves (its true velocity, else
    its heading) when :func:`free_spot`, else the first free one nearer by steps of 0.25 m down to
    ``nearest`` (default: ``distance``); None when none is free."""
    pose = np.asarray(lab.robot.ground_truth_pose(), dtype=float)
    v = np.asarray(lab.robot.robot.measured_velocity(), dtype=float)
    heading = pose[2] + (math.atan2(v[1], v[0]) if math.hypot(v[0], v[1]) > 0.05 else 0.0)
    ahead = np.array([math.cos(heading), math.sin(heading)])
    d = float(distance)
    while d >= (distance if nearest is None else nearest) - 1e-9:
        spot = pose[:2] + d * ahead
        if free_spot(lab, spot, radius, static_map):
            return spot
        d -= 0.25
    return None


def laser_sees(lab, center: Sequence[float], size: Sequence[float], yaw: float = 0.0, margin: float = 0.05) -> bool:
    """A beam of the robot's laser scan now ends on the box (``center`` ``(x, y)``, ``size``
    ``(length, width, ...)``, ``yaw``) within ``margin``."""
    scan = lab.robot.laser_scan()
    if scan is None:
        return False
    ranges = np.asarray(scan.ranges, dtype=float)
    ok = np.isfinite(ranges)
    if not ok.any():
        return False
    angles = scan.angle_min + scan.angle_increment * np.arange(len(ranges))
    ox, oy = scan.origin[0], scan.origin[1]
    pts = np.column_stack([ox + ranges[ok] * np.cos(angles[ok]), oy + ranges[ok] * np.sin(angles[ok])])
    in_map = transform_points(lab.robot.ground_truth_pose(), pts)
    box_pose = (float(center[0]), float(center[1]), float(yaw))
    local = inverse_transform_points(box_pose, in_map)
    inside = (np.abs(local[:, 0]) <= 0.5 * size[0] + margin) & (np.abs(local[:, 1]) <= 0.5 * size[1] + margin)
    return bool(inside.any())


class StraightWalker:
    """Drives ``person`` straight at the robot's true position (see the module docstring).

    Args:
        lab: The simulated lab.
        person: The :class:`~anticipate.sim.people.SimPerson`.
        speed: Walking speed, m/s.
        away: Where it walks off to after standing still ``wait`` s, ``(x, y)``.
        wait: How long it stands before walking off, s.
        on_sample: Called at every policy tick with the walker (observers: the guard's status).

    Attributes:
        state: ``approach``, ``stopping``, ``standing``, ``leaving``.
        min_clearance: Least robot-to-person clearance seen (robot footprint to its nearest
            ground-projected keypoint), m.
        walking_min_clearance: The least while the person walked at the robot (faster than
            :data:`WALKING_SPEED`), m.
        robot_speed_at_min: The robot's true speed then, m/s.
        approach_speed_at_min: Its component toward the person, m/s (negative: away from them).
    """

    def __init__(self, lab, person, speed: float, away: ArrayLike, wait: float = 2.0,
                 on_sample: Callable[[StraightWalker], None] | None = None) -> None:
        self.lab = lab
        self.person = person
        self.speed = float(speed)
        self.away = np.asarray(away, dtype=float)[:2]
        self.wait = float(wait)
        self.on_sample = on_sample
        self.state = "approach"
        self.min_clearance = math.inf
        self.walking_min_clearance = math.inf
        self.robot_speed_at_min = math.nan
        self.approach_speed_at_min = math.nan
        self._stood_at: float | None = None
        self._best = (math.inf, float(lab.world.time))  # (least clearance to the robot, when)
        # the person's braking to a zero velocity command (SimPerson.update: twice its walking
        # acceleration)
        self._decel = 2.0 * float(person.params.accel)
        lab.world.add_step_hook(self.step, rate=_WALKER_RATE)

    def clearance(self) -> float:
        """Robot footprint to the person's nearest ground-projected keypoint now (ground truth), m."""
        robot_xy = np.asarray(self.lab.robot.ground_truth_pose()[:2], dtype=float)
        kp = np.asarray(self.person.keypoints(), dtype=float)[:, :2]
        return float(np.min(np.linalg.norm(kp - robot_xy, axis=1))) - float(self.lab.robot.footprint_radius)

    def step(self, dt: float) -> None:
        """The walker's policy tick (a world step hook)."""
        now = float(self.lab.world.time)
        clearance = self.clearance()
        self.min_clearance = min(self.min_clearance, clearance)
        walking = (self.state in ("approach", "stopping")
                   and float(np.hypot(*self.person.velocity()[:2])) > WALKING_SPEED)
        if walking and clearance < self.walking_min_clearance:
            self.walking_min_clearance = clearance
            pose = self.lab.robot.ground_truth_pose()
            v = np.asarray(self.lab.robot.robot.measured_velocity(), dtype=float)[:2]
            c, s = math.cos(pose[2]), math.sin(pose[2])
            v_map = np.array([c * v[0] - s * v[1], s * v[0] + c * v[1]])
            toward = self.person.root()[:2] - np.asarray(pose[:2], dtype=float)
            self.robot_speed_at_min = float(np.hypot(*v))
            self.approach_speed_at_min = float(v_map @ toward / max(float(np.hypot(*toward)), 1e-9))
        if self.state == "approach":
            own = float(np.hypot(*self.person.velocity()[:2]))
            if clearance < self._best[0] - 0.05:
                self._best = (clearance, now)
            blocked = now - self._best[1] > BLOCKED_TIME
            if blocked or clearance <= STOP_CLEARANCE + own * own / (2.0 * self._decel) + own / _WALKER_RATE:
                self.person.set_velocity_command(0.0, 0.0, 0.0)  # (brakes as hard as it walks off)
                self.state = "stopping"
            else:
                robot_xy = np.asarray(self.lab.robot.ground_truth_pose()[:2], dtype=float)
                d = robot_xy - self.person.root()[:2]
                heading = math.atan2(d[1], d[0])
                turn = float(np.clip(4.0 * wrap_angle(heading - self.person.pose()[2]), -2.0, 2.0))
                self.person.set_velocity_command(self.speed * math.cos(heading), self.speed * math.sin(heading), turn)
        elif self.state == "stopping":
            if float(np.hypot(*self.person.velocity()[:2])) < 0.05:
                self.state = "standing"
                self._stood_at = now
        elif self.state == "standing":
            assert self._stood_at is not None
            if now - self._stood_at >= self.wait:
                self.person.walk_to(self.away, 1.2)
                self.state = "leaving"
        if self.on_sample is not None:
            self.on_sample(self)
