r"""How a simulated person walks: the desired velocity of each walking mode, along its route.

Pure (plain floats: it runs every physics step for every person). :class:`WalkController` holds
one of four modes and gives, at the person's pose, the map-frame velocity and yaw rate it wants:

- ``idle``: standing, optionally turning on the spot to a yaw (:meth:`WalkController.turn_to`);
- ``goal`` (:meth:`WalkController.walk_to`): walk to a goal at a speed, then turn to a final
  yaw if one was given;
- ``waypoints`` (:meth:`WalkController.follow_waypoints`): walk a list from a start time, waiting
  at each waypoint as long as asked (or walking through it without stopping), optionally turning
  back at the last one and walking the list backwards to where the walk began, optionally in a
  loop;
- ``velocity`` (:meth:`WalkController.set_velocity_command`): a map-frame velocity command, used
  while carrying (no route, no avoidance: the carry controller moves the person).

**Walking to a target** (a goal or a waypoint): the person follows its route, the points before
the target that the crowd (:mod:`anticipate.sim.crowd`) planned round walls and furniture
(:meth:`WalkController.set_route`; none: straight). Its preferred velocity :math:`v^0 = s\,e`
points at the next route point :math:`c` (passed within ``pass_radius``); its speed is the
target's, limited so that it can turn at :math:`c` and stop on the target:

.. math::

    s = \min\Big(s_{\max},\ \sqrt{v_c^2 + 2 a\, |c - x|},\ \sqrt{2 a\, \ell}\Big), \qquad
    v_c = \min\Big(s_{\max},\ \sqrt{\frac{2 a\, \delta}{\sin(\theta_c / 2)}}\Big),

with :math:`a` the body's acceleration, :math:`\ell` the length left along the route to a target
it stops on, :math:`\theta_c` the turn at :math:`c` and :math:`\delta` the ``corner_deviation``
it may swing out there. Starting from a stand it first turns toward :math:`c` (it walks only
roughly facing it). The crowd's steering (:meth:`WalkController.set_steering`: the social
force's correction and the contact guard of :mod:`anticipate.sim.social_force`) is added to
:math:`v^0`; the result is capped at :math:`s_{\max}` and projected onto the guard's half-planes.
While moving the person faces the way it walks.

The person's body (:class:`~anticipate.sim.people.SimPerson`) limits the acceleration toward that
velocity and moves its physical body.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np

from anticipate.scenario_specs import WaypointSpec
from anticipate.sim.person_model import PersonBody
from anticipate.sim.social_force import AvoidanceParams, Guard, apply_guards

__all__ = ["WalkController", "WalkTarget", "wrap_yaw"]

_TURN_GAIN = 4.0
"""Yaw rate per radian of yaw error, 1/s."""

_STANDING = 0.3
"""Below this speed a person turns toward its way before it walks, m/s."""

_FACE_SPEED = 0.2
"""Above this speed a person faces the way it walks (below: its route's direction), m/s."""

_STOPPED = 0.1
"""A person on its goal has stopped there below this speed, m/s."""

WalkTarget = tuple[int, float, float, float]
"""What a walk heads for now: ``(leg, x, y, speed)``; ``leg`` counts the targets walked to."""


def wrap_yaw(a: float) -> float:
    """Scalar :func:`anticipate.geometry.wrap_angle` to [-pi, pi) (the per-step controllers of the
    people avoid numpy's per-call overhead)."""
    return (a + math.pi) % (2.0 * math.pi) - math.pi


class WalkController:
    """The walking mode of a simulated person and the velocity it asks for (module docstring).

    Args:
        body: The person's gait parameters (``arrive_tolerance``, ``yaw_tolerance``, ``accel``,
            ``pass_radius``, ``corner_deviation``).

    Attributes:
        mode: ``idle``, ``goal``, ``waypoints`` or ``velocity``.
        arrived: The last walk (goal, turn or scripted path) is finished.
        velocity_command: The ``(vx, vy, omega)`` of the ``velocity`` mode.
        time: The controller's clock, s (advanced by :meth:`advance`).
        route: The route points still ahead before the current target.
        preferred: The preferred velocity of the last step as ``(ex, ey, speed)``: its unit
            direction and its speed (the social force's :math:`e_i` and :math:`|v^0_i|`).
    """

    def __init__(self, body: PersonBody) -> None:
        self.body = body
        self.mode = "idle"
        self.arrived = True
        self.velocity_command = np.zeros(3)
        self.time = 0.0
        self.route: list[tuple[float, float]] = []
        self.preferred = (1.0, 0.0, 0.0)
        self._guard_law = (0.0, 0.0)   # the guard's (a_g, g_s), with its half-planes
        self._leg = 0
        self._steer: tuple[float, float] = (0.0, 0.0)
        self._guards: Sequence[Guard] = ()
        self._goal: tuple[float, float] | None = None
        self._goal_speed = 0.0
        self._face_yaw: float | None = None
        self._turn_yaw: float | None = None
        self._waypoints: list[WaypointSpec] = []
        self._wp_index = 0
        self._wp_step = 1
        self._wp_start = 0.0
        self._wp_loop = False
        self._wp_turn_back = False
        self._wp_offset = 0   # 1 once the walk's origin heads the list (turn_back)
        self._wait_until: float | None = None

    @property
    def walking(self) -> bool:
        """True while moving under a walking mode (goal or waypoints) or a velocity command."""
        return (self.mode in ("goal", "waypoints") and not self.arrived) or (
            self.mode == "velocity" and bool(np.any(self.velocity_command != 0.0)))

    @property
    def waypoint_index(self) -> int:
        """Index of the waypoint walked to (or waited at) now; -1: back to where the walk began."""
        return self._wp_index - self._wp_offset

    # ---- commands ------------------------------------------------------------------------------
    def _new_leg(self) -> None:
        """A new target: the route and the steering of the last one no longer apply."""
        self._leg += 1
        self.route = []
        self._steer = (0.0, 0.0)
        self._guards = ()

    def walk_to(self, xy: Sequence[float], speed: float, face_yaw: float | None = None) -> None:
        """Walks to ``xy`` at ``speed`` m/s, turning toward it; then turns to ``face_yaw`` if given
        (the same goal again keeps the walk's route)."""
        goal = (float(xy[0]), float(xy[1]))
        same = (self.mode == "goal" and self._goal is not None
                and math.hypot(goal[0] - self._goal[0], goal[1] - self._goal[1]) < 0.01)
        if not same:
            self._new_leg()
        self.mode = "goal"
        self._goal = goal
        self._goal_speed = max(0.0, float(speed))
        self._face_yaw = None if face_yaw is None else float(face_yaw)
        self.arrived = False

    def follow_waypoints(self, waypoints: Sequence[WaypointSpec], start_time: float,
                         loop: bool = False, turn_back: bool = False) -> None:
        """Walks the waypoints in order from time ``start_time``; with ``turn_back`` it walks them
        back from the last one to the first and on to where the walk began; with ``loop`` it
        repeats (forward again from the first waypoint, or back and forth)."""
        self._new_leg()
        self.mode = "waypoints"
        self._waypoints = list(waypoints)
        self._wp_offset = 0
        self._wp_index = 0
        self._wp_step = 1
        self._wp_start = float(start_time)
        self._wp_loop = bool(loop)
        self._wp_turn_back = bool(turn_back)
        self._wait_until = None
        self._goal = None
        self.arrived = not self._waypoints

    def stop(self) -> None:
        """Stands still."""
        self._new_leg()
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
        if self.mode != "velocity":
            self._new_leg()
        self.mode = "velocity"
        self.velocity_command = np.array([vx, vy, omega], dtype=float)
        self.arrived = False

    # ---- the crowd's inputs --------------------------------------------------------------------
    def target(self) -> WalkTarget | None:
        """What the walk heads for now, None while it stands, waits, turns or is commanded."""
        if self.arrived:
            return None
        if self.mode == "goal" and self._goal is not None:
            return self._leg, self._goal[0], self._goal[1], self._goal_speed
        if self.mode == "waypoints" and self._waypoints and self.time >= self._wp_start \
                and self._wait_until is None:
            wp = self._waypoints[self._wp_index]
            return self._leg, float(wp.xy[0]), float(wp.xy[1]), float(wp.speed)
        return None

    def set_route(self, leg: int, points: Sequence[Sequence[float]]) -> None:
        """The route points before the target of ``leg`` (ignored once the target changed)."""
        if leg == self._leg:
            self.route = [(float(q[0]), float(q[1])) for q in points]

    def set_steering(self, leg: int, dv: tuple[float, float], guards: Sequence[Guard],
                     params: AvoidanceParams) -> None:
        """The crowd's correction ``dv`` and the guard's half-planes (with the braking law of
        ``params``) for the walk to ``leg``."""
        if leg == self._leg:
            self._steer = dv
            self._guards = guards
            self._guard_law = (params.guard_decel, params.guard_gap)

    # ---- stepping ------------------------------------------------------------------------------
    def advance(self, dt: float) -> None:
        """Advances the controller's clock by ``dt``."""
        self.time += dt

    def desired_motion(self, x: float, y: float, yaw: float,
                       speed_now: float = 0.0) -> tuple[float, float, float]:
        """Desired map-frame velocity ``(vx, vy)`` and yaw rate of the current mode at pose
        ``(x, y, yaw)`` moving at ``speed_now``; marks the walk arrived when it is done."""
        bp = self.body
        if self.mode == "velocity":
            v = self.velocity_command
            return float(v[0]), float(v[1]), float(v[2])
        if self.mode == "waypoints":
            return self._waypoint_motion(x, y, yaw, speed_now)
        if self.mode == "goal" and self._goal is not None:
            vx, vy, om, done = self._walk_motion(x, y, yaw, speed_now, self._goal, self._goal_speed,
                                                 None, self._face_yaw)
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

    def _walk_motion(self, x: float, y: float, yaw: float, speed_now: float,
                     goal: tuple[float, float], speed: float, after: tuple[float, float] | None,
                     face_yaw: float | None) -> tuple[float, float, float, bool]:
        """Velocity and yaw rate toward ``goal`` along the route (module docstring); ``after``: the
        point beyond a goal walked through (None: stop on it). Returns ``(vx, vy, omega, done)``."""
        bp = self.body
        gx, gy = goal
        dist = math.hypot(gx - x, gy - y)
        if after is None and dist < bp.arrive_tolerance:
            if face_yaw is None:
                return 0.0, 0.0, 0.0, speed_now < _STOPPED
            e = wrap_yaw(face_yaw - yaw)
            return 0.0, 0.0, _TURN_GAIN * e, abs(e) < bp.yaw_tolerance
        if after is not None and dist < bp.pass_radius and not self.route:
            return 0.0, 0.0, 0.0, True
        route = self.route
        while route and math.hypot(route[0][0] - x, route[0][1] - y) < bp.pass_radius:
            route.pop(0)
        points = [*route, goal]
        cx, cy = points[0]
        to_c = math.hypot(cx - x, cy - y)
        beyond = points[1] if len(points) > 1 else after
        limit = speed
        if beyond is not None and to_c > 1e-9:
            ax, ay = (cx - x) / to_c, (cy - y) / to_c
            bx, by = beyond[0] - cx, beyond[1] - cy
            nb = math.hypot(bx, by)
            if nb > 1e-9:
                turn = math.acos(max(-1.0, min(1.0, (ax * bx + ay * by) / nb)))
                half = math.sin(0.5 * turn)
                v_c = speed if half < 1e-3 else min(speed, math.sqrt(2.0 * bp.accel * bp.corner_deviation / half))
                limit = min(limit, math.sqrt(v_c * v_c + 2.0 * bp.accel * to_c))
        if after is None:
            left = to_c + sum(math.hypot(q[0] - p[0], q[1] - p[1])
                              for p, q in zip(points[:-1], points[1:], strict=True))
            limit = min(limit, math.sqrt(2.0 * bp.accel * max(left - 0.5 * bp.arrive_tolerance, 0.0)))
        heading = math.atan2(cy - y, cx - x)
        yaw_err = wrap_yaw(heading - yaw)
        align = 1.0
        if speed_now < _STANDING:   # from a stand: turn, then go
            align = max(0.0, math.cos(yaw_err)) ** 2 if abs(yaw_err) < 1.2 else 0.0
        v = limit * align / max(to_c, 1e-9)
        vx, vy = (cx - x) * v, (cy - y) * v
        self.preferred = (math.cos(heading), math.sin(heading), limit * align)
        dvx, dvy = self._steer
        vx, vy = vx + dvx, vy + dvy
        n = math.hypot(vx, vy)
        if n > speed:
            vx, vy = vx * speed / n, vy * speed / n
        if self._guards:
            vx, vy = apply_guards(vx, vy, x, y, self._guards, *self._guard_law)
        if math.hypot(vx, vy) > _FACE_SPEED:
            heading = math.atan2(vy, vx)
        return vx, vy, _TURN_GAIN * wrap_yaw(heading - yaw), False

    def _waypoint_motion(self, x: float, y: float, yaw: float, speed_now: float) -> tuple[float, float, float]:
        if self.time < self._wp_start or not self._waypoints:
            return 0.0, 0.0, 0.0
        if self._wp_turn_back and not self._wp_offset:   # the walk begins: the way back ends here
            self._waypoints.insert(0, WaypointSpec((x, y), self._waypoints[0].speed))
            self._wp_offset = self._wp_index = 1
        if self._wait_until is not None:
            if self.time < self._wait_until:
                return 0.0, 0.0, 0.0
            self._wait_until = None
            self._advance_waypoint()
            if self.arrived:
                return 0.0, 0.0, 0.0
        wp = self._waypoints[self._wp_index]
        nxt = self._next_index()
        after = None
        if not wp.stop and nxt is not None:
            q = self._waypoints[nxt].xy
            after = (float(q[0]), float(q[1]))
        vx, vy, om, done = self._walk_motion(x, y, yaw, speed_now, (float(wp.xy[0]), float(wp.xy[1])),
                                             wp.speed, after, None)
        if done:
            if wp.wait_s > 0.0:
                self._wait_until = self.time + wp.wait_s
                self._new_leg()
            else:
                self._advance_waypoint()
        return vx, vy, om

    def _next_index(self) -> int | None:
        """The waypoint after the current one (and the direction it is walked in), None at the end."""
        k, step, n = self._wp_index, self._wp_step, len(self._waypoints)
        if 0 <= k + step < n:
            return k + step
        if step > 0 and self._wp_turn_back and n > 1:
            return k - 1
        if not self._wp_loop:
            return None
        if step < 0:
            return 1 if n > 1 else 0
        return 0

    def _advance_waypoint(self) -> None:
        k, step = self._wp_index, self._wp_step
        nxt = self._next_index()
        self._new_leg()
        if nxt is None:
            self.arrived = True
            self.mode = "idle"
            self._turn_yaw = None
            return
        if not 0 <= k + step < len(self._waypoints):
            # at an end: turn back, or (a loop) start again from the first waypoint
            self._wp_step = -step if (self._wp_turn_back and len(self._waypoints) > 1) else 1
        self._wp_index = nxt
