"""How a simulated person walks: the desired velocity of each walking mode.

Pure (plain floats: it runs every physics step for every person). :class:`WalkController` holds
one of four modes and gives, at the person's pose, the map-frame velocity and yaw rate it wants:

- ``idle``: standing, optionally turning on the spot to a yaw (:meth:`WalkController.turn_to`);
- ``goal`` (:meth:`WalkController.walk_to`): turn toward the goal, walk at a speed (only roughly
  facing it), brake to stop on it, then turn to a final yaw if one was given;
- ``waypoints`` (:meth:`WalkController.follow_waypoints`): walk a list from a start time, waiting
  at each waypoint as long as asked, optionally in a loop;
- ``velocity`` (:meth:`WalkController.set_velocity_command`): a map-frame velocity command, used
  while carrying.

The person's body (:class:`~anticipate.sim.people.SimPerson`) limits the acceleration toward that
velocity and moves its physical body.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from anticipate.scenario_specs import WaypointSpec
from anticipate.sim.person_model import PersonBody

__all__ = ["WalkController", "wrap_yaw"]

_TURN_GAIN = 4.0
"""Yaw rate per radian of yaw error, 1/s."""


def wrap_yaw(a: float) -> float:
    """Scalar :func:`anticipate.geometry.wrap_angle` to [-pi, pi) (the per-step controllers of the
    people avoid numpy's per-call overhead)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class WalkController:
    """The walking mode of a simulated person and the velocity it asks for (module docstring).

    Args:
        body: The person's gait parameters (``arrive_tolerance``, ``yaw_tolerance``, ``accel``).

    Attributes:
        mode: ``idle``, ``goal``, ``waypoints`` or ``velocity``.
        arrived: The last walk (goal, turn or scripted path) is finished.
        velocity_command: The ``(vx, vy, omega)`` of the ``velocity`` mode.
        time: The controller's clock, s (advanced by :meth:`advance`).
    """

    def __init__(self, body: PersonBody) -> None:
        self.body = body
        self.mode = "idle"
        self.arrived = True
        self.velocity_command = np.zeros(3)
        self.time = 0.0
        self._goal: np.ndarray | None = None
        self._goal_speed = 0.0
        self._face_yaw: float | None = None
        self._turn_yaw: float | None = None
        self._waypoints: list[WaypointSpec] = []
        self._wp_index = 0
        self._wp_start = 0.0
        self._wp_loop = False
        self._wait_until: float | None = None

    @property
    def walking(self) -> bool:
        """True while moving under a walking mode (goal or waypoints) or a velocity command."""
        return (self.mode in ("goal", "waypoints") and not self.arrived) or (
            self.mode == "velocity" and bool(np.any(self.velocity_command != 0.0)))

    # ---- commands ------------------------------------------------------------------------------
    def walk_to(self, xy: Sequence[float], speed: float, face_yaw: float | None = None) -> None:
        """Walks to ``xy`` at ``speed`` m/s, turning toward it; then turns to ``face_yaw`` if given."""
        self.mode = "goal"
        self._goal = np.asarray(xy, dtype=float)[:2].copy()
        self._goal_speed = max(0.0, float(speed))
        self._face_yaw = None if face_yaw is None else float(face_yaw)
        self.arrived = False

    def follow_waypoints(self, waypoints: Sequence[WaypointSpec], start_time: float,
                         loop: bool = False) -> None:
        """Walks the waypoints in order from time ``start_time`` (repeating if ``loop``)."""
        self.mode = "waypoints"
        self._waypoints = list(waypoints)
        self._wp_index = 0
        self._wp_start = float(start_time)
        self._wp_loop = bool(loop)
        self._wait_until = None
        self._goal = None
        self.arrived = not self._waypoints

    def stop(self) -> None:
        """Stands still."""
        self.mode = "idle"
        self._goal = None
        self._turn_yaw = None
        self.velocity_command[:] = 0.0
        self.arrived = True

    def turn_to(self, yaw: float) -> None:
        """Stops walking and turns on the spot to ``yaw``."""
        self.stop()
        self._turn_yaw = float(yaw)
        self.arrived = False

    def set_velocity_command(self, vx: float, vy: float, omega: float) -> None:
        """Moves with a map-frame velocity; replaces other modes."""
        self.mode = "velocity"
        self.velocity_command = np.array([vx, vy, omega], dtype=float)
        self.arrived = False

    # ---- stepping ------------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Advances the controller's clock by ``dt``."""
        self.time += dt

    def desired_motion(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        """Desired map-frame velocity ``(vx, vy)`` and yaw rate of the current mode at pose
        ``(x, y, yaw)``; marks the walk arrived when it is done."""
        bp = self.body
        if self.mode == "velocity":
            v = self.velocity_command
            return float(v[0]), float(v[1]), float(v[2])
        if self.mode == "waypoints":
            return self._waypoint_motion(x, y, yaw)
        if self.mode == "goal" and self._goal is not None:
            vx, vy, om, done = self._goal_motion(x, y, yaw, float(self._goal[0]), float(self._goal[1]),
                                                 self._goal_speed, self._face_yaw)
            if done:
                self.arrived = True
            return vx, vy, om
        if self._turn_yaw is not None:
            err = wrap_yaw(self._turn_yaw - yaw)
            if abs(err) < bp.yaw_tolerance:
                self.arrived = True
                return 0.0, 0.0, 0.0
            return 0.0, 0.0, _TURN_GAIN * err
        return 0.0, 0.0, 0.0

    def _goal_motion(self, x: float, y: float, yaw: float, gx: float, gy: float, speed: float,
                     face_yaw: float | None) -> tuple[float, float, float, bool]:
        """Velocity ``(vx, vy)`` and yaw rate toward the goal ``(gx, gy)``: turn toward it first,
        brake to stop on it. Returns ``(vx, vy, omega, done)``."""
        bp = self.body
        ex, ey = gx - x, gy - y
        dist = math.hypot(ex, ey)
        if dist < bp.arrive_tolerance:
            if face_yaw is None:
                return 0.0, 0.0, 0.0, True
            e = wrap_yaw(face_yaw - yaw)
            return 0.0, 0.0, _TURN_GAIN * e, abs(e) < bp.yaw_tolerance
        heading = math.atan2(ey, ex)
        yaw_err = wrap_yaw(heading - yaw)
        omega = _TURN_GAIN * yaw_err
        # Walk only roughly facing the goal (people turn, then go); brake to stop on the goal.
        align = max(0.0, math.cos(yaw_err)) ** 2 if abs(yaw_err) < 1.2 else 0.0
        brake = math.sqrt(2.0 * bp.accel * max(dist - 0.5 * bp.arrive_tolerance, 0.0))
        v = min(speed, brake) * align / dist
        return ex * v, ey * v, omega, False

    def _waypoint_motion(self, x: float, y: float, yaw: float) -> tuple[float, float, float]:
        if self.time < self._wp_start or not self._waypoints:
            return 0.0, 0.0, 0.0
        if self._wait_until is not None:
            if self.time < self._wait_until:
                return 0.0, 0.0, 0.0
            self._wait_until = None
            self._advance_waypoint()
            if self.arrived:
                return 0.0, 0.0, 0.0
        wp = self._waypoints[self._wp_index]
        vx, vy, om, done = self._goal_motion(x, y, yaw, float(wp.xy[0]), float(wp.xy[1]), wp.speed, None)
        if done:
            if wp.wait_s > 0.0:
                self._wait_until = self.time + wp.wait_s
            else:
                self._advance_waypoint()
        return vx, vy, om

    def _advance_waypoint(self) -> None:
        if self._wp_index + 1 < len(self._waypoints):
            self._wp_index += 1
        elif self._wp_loop:
            self._wp_index = 0
        else:
            self.arrived = True
            self.mode = "idle"
            self._turn_yaw = None
