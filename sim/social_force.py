r"""Local avoidance of a walking person: a social-force model and a contact guard.

Pure (plain floats: it runs for every walking person many times a second). A person ``i`` at
:math:`x_i` with radius :math:`r_i` walks with a preferred velocity :math:`v^0_i = s_i e_i` (its
speed toward the next point of its route, :mod:`anticipate.sim.walking`). The social-force model
(Helbing & Molnár 1995) moves it by

.. math::

    \frac{dv_i}{dt} = \frac{v^0_i - v_i}{\tau} + \sum_j f_{ij} + \sum_o f_{io},

and here the body's bounded acceleration relaxes its velocity toward the steady state of that
equation, :math:`v^*_i = v^0_i + \tau \sum_j f_{ij} + \sum_o \Delta v_{io}` (:func:`steering`).

**Agents** ``j`` (other people, the robot) repel along the direction in which they would come
closest within a horizon :math:`T` (the anticipatory form of Zanlungo et al. 2011): with
:math:`r = x_i - x_j`, :math:`u = v^0_i - v_j` and
:math:`t^* = \mathrm{clip}(-r \cdot u / |u|^2, 0, T)`, the predicted offset is
:math:`q = r + u t^*`, :math:`n_{ij} = q / |q|` and

.. math::

    f_{ij} = A\, e^{(r_i + r_j - |q|)/B}\, w(\varphi_{ij})\, n_{ij}, \qquad
    w(\varphi) = \lambda + (1 - \lambda) \frac{1 + \cos\varphi}{2},

where :math:`\cos\varphi_{ij} = -e_i \cdot (x_i - x_j)/|x_i - x_j|` (an agent ahead weighs fully,
one behind :math:`\lambda`); the sum fades in with the preferred speed, by
:math:`\min(1, |v^0_i| / v_f)`, so a person braking onto its goal or turning on the spot to set
off is not pushed about (the guard still keeps it clear). When the two would meet head on (:math:`q` shorter than
:attr:`~AvoidanceParams.head_on` while :math:`r` and :math:`u` are aligned) :math:`n_{ij}` is the
right of :math:`e_i`: both keep right.

**Obstacles** ``o`` (furniture footprints, walls: rectangles) act on the velocity only while the
person heads toward them, in proportion to its own speed, so that it stops on a goal beside a
table and walks along a wall undisturbed: with the body's gap :math:`g_{io}` to the rectangle,
the outward normal :math:`n_{io}` at the nearest point, the tangent :math:`t_{io}` on the side
:math:`e_i` already leans to (the right of :math:`e_i` when it heads straight at it) and
:math:`c = \max(0, -e_i \cdot n_{io})`,

.. math::

    \Delta v_{io} = |v^0_i|\, k_o\, e^{-\max(g_{io}, 0)/B_o}\, c\, (n_{io} + m_o t_{io}),

where :math:`m_o` is 1 for an obstacle that moves (faster than
:attr:`~AvoidanceParams.moving_speed`: a carried table in the way, which the route has not yet
gone round) and 0 for one that stands (the route goes round those; a person whose goal lies
behind one stops at it instead of sliding along it).

**Contact guard** (:func:`steering`, :func:`apply_guards`): whatever the forces, a person never
walks into anything. For every obstacle and agent within :attr:`~AvoidanceParams.guard_range`,
the speed of approach (relative to the other's velocity :math:`v_o`) is limited to what it can
still brake from before the gap falls to :math:`g_s`:

.. math::

    -(v - v_o) \cdot n \le \sqrt{2\, a_g \max(0, g - g_s)},

applied by projecting the velocity onto each such half-plane in turn; between two updates of the
guards the gap is carried along with the person's own motion, :math:`g = g_0 + n \cdot (x - x_0)`.

The parameters and their defaults are :class:`AvoidanceParams`.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

__all__ = ["AvoidanceParams", "Agent", "Rect", "Guard", "rect", "rect_gap", "steering", "apply_guards"]

Agent = tuple[float, float, float, float, float]
"""Another agent: ``(x, y, vx, vy, radius)`` in ``map``."""

Rect = tuple[float, float, float, float, float, float, float]
"""A rectangle prepared for :func:`rect_gap`: ``(x, y, cos theta, sin theta, half length,
half width, half diagonal)``."""

Guard = tuple[float, float, float, float, float, float, float]
"""One half-plane of the contact guard: ``(nx, ny, x0, y0, gap0, vx_other, vy_other)``."""


@dataclass(frozen=True)
class AvoidanceParams:
    """Tuning constants of the people's avoidance (module docstring) and of their replanning.

    Attributes:
        rate: Updates per simulated second of the avoidance and the route checks, Hz.
        tau: Relaxation time :math:`\\tau` of the social force, s.
        strength: Agent repulsion :math:`A`, m/s^2 (Helbing & Molnár's order of magnitude).
        reach: Agent repulsion range :math:`B`, m.
        anisotropy: Weight :math:`\\lambda` of an agent behind the person (1: isotropic).
        horizon: Prediction horizon :math:`T` of the agents' closest approach, s.
        head_on: Miss distance under which two agents meet head on (both keep right), m.
        agent_range: Agents farther than this are ignored, m.
        fade_speed: Preferred speed :math:`v_f` from which the agents' force acts in full, m/s.
        robot_margin: Added to the robot's footprint radius: the room people leave a machine (its
            arms, the edge of what it holds, and the personal space they keep from it), m.
        partner_margin: The same for the co-carrier, who works with the robot at arm's length, m.
        obstacle_gain: Obstacle deflection :math:`k_o` (1: stops on contact when heading straight in).
        obstacle_reach: Obstacle range :math:`B_o`, m.
        obstacle_range: Obstacles whose gap is larger are ignored, m.
        moving_speed: An obstacle faster than this moves (the person also slides along it), m/s.
        guard_range: Guards are kept for obstacles and agents within this gap, m (the braking
            distance from a run).
        guard_decel: Deceleration :math:`a_g` the guard allows for, m/s^2 (below the body's limit).
        guard_gap: Gap :math:`g_s` at which the approach stops, m.
        clearance: Distance the route keeps between the person's centre and obstacles, m.
        door_clearance: The same where ``clearance`` leaves no way (a door), m.
        replan_moved: A piece of furniture moved this far (or its corners did, by turning) since
            the route was planned: plan again, m.
        replan_interval: Least time between two checks (and plans) of one person's route, but for
            a new target or a block, s.
        stall_time: No progress of ``stall_progress`` on the route for this long: blocked, s.
        stall_progress: Progress that counts, m.
        blocked_time: After a block, the robot and people who stand still are obstacles of the
            route for this long, s.
        standing_speed: An agent slower than this stands (a route obstacle when blocked), m/s.
    """

    rate: float = 20.0
    tau: float = 0.5
    strength: float = 2.1
    reach: float = 0.3
    anisotropy: float = 0.35
    horizon: float = 1.5
    head_on: float = 0.05
    agent_range: float = 5.0
    fade_speed: float = 0.5
    robot_margin: float = 0.5
    partner_margin: float = 0.1
    obstacle_gain: float = 1.0
    obstacle_reach: float = 0.2
    obstacle_range: float = 1.0
    moving_speed: float = 0.05
    guard_range: float = 3.0
    guard_decel: float = 1.2
    guard_gap: float = 0.05
    clearance: float = 0.4
    door_clearance: float = 0.3
    replan_moved: float = 0.1
    replan_interval: float = 0.5
    stall_time: float = 2.0
    stall_progress: float = 0.1
    blocked_time: float = 4.0
    standing_speed: float = 0.2


def rect(x: float, y: float, theta: float, length: float, width: float) -> Rect:
    """A rectangle centred at ``(x, y)``, its length along ``theta``, prepared for :func:`rect_gap`."""
    return (x, y, math.cos(theta), math.sin(theta), 0.5 * length, 0.5 * width, 0.5 * math.hypot(length, width))


def rect_gap(px: float, py: float, r: Rect) -> tuple[float, float, float]:
    """Distance from ``(px, py)`` to the rectangle (negative inside) and the outward unit normal
    ``(nx, ny)`` at its nearest boundary point."""
    cx, cy, c, s, hx, hy, _ = r
    dx, dy = px - cx, py - cy
    u, v = c * dx + s * dy, -s * dx + c * dy
    qu, qv = abs(u) - hx, abs(v) - hy
    if qu > 0.0 or qv > 0.0:
        eu = math.copysign(max(qu, 0.0), u)
        ev = math.copysign(max(qv, 0.0), v)
        d = math.hypot(eu, ev)
        nu, nv = eu / d, ev / d
    elif qu > qv:
        d, nu, nv = qu, math.copysign(1.0, u), 0.0
    else:
        d, nu, nv = qv, 0.0, math.copysign(1.0, v)
    return d, c * nu - s * nv, s * nu + c * nv


def steering(px: float, py: float, ex: float, ey: float, speed: float, radius: float,
             agents: Sequence[Agent], obstacles: Sequence[tuple[Rect, float, float]],
             params: AvoidanceParams) -> tuple[float, float, list[Guard]]:
    """The social force's correction :math:`v^* - v^0` and the contact guard's half-planes at the
    person's position (module docstring).

    Args:
        px: The person's x, m.
        py: Its y, m.
        ex: x of the unit direction :math:`e_i` of its preferred velocity.
        ey: y of it.
        speed: Its preferred speed :math:`|v^0_i|`, m/s.
        radius: Its body radius, m.
        agents: The other agents (their velocity is also the guard's :math:`v_o`).
        obstacles: The obstacles, each with its velocity ``(rect, vx, vy)``.
        params: The model's constants.

    Returns:
        ``(dvx, dvy, half_planes)``: the correction, m/s, and the guard for :func:`apply_guards`.
    """
    P = params
    half_planes: list[Guard] = []
    fx = fy = 0.0
    for ax, ay, avx, avy, ar in agents:
        rx, ry = px - ax, py - ay
        d = math.hypot(rx, ry)
        if d > P.agent_range or d < 1e-9:
            continue
        if d - radius - ar < P.guard_range:
            half_planes.append((rx / d, ry / d, px, py, d - radius - ar, avx, avy))
        ux, uy = speed * ex - avx, speed * ey - avy
        uu = ux * ux + uy * uy
        t = 0.0 if uu < 1e-12 else min(max(-(rx * ux + ry * uy) / uu, 0.0), P.horizon)
        qx, qy = rx + ux * t, ry + uy * t
        dq = math.hypot(qx, qy)
        if dq < P.head_on:
            nx, ny = ey, -ex   # head on: to the right
        else:
            nx, ny = qx / dq, qy / dq
        cos_phi = -(rx * ex + ry * ey) / d
        w = P.anisotropy + (1.0 - P.anisotropy) * 0.5 * (1.0 + cos_phi)
        mag = P.strength * math.exp((radius + ar - dq) / P.reach) * w
        fx += mag * nx
        fy += mag * ny
    fade = P.tau * min(1.0, speed / P.fade_speed)
    dvx, dvy = fade * fx, fade * fy
    reach = max(P.guard_range, P.obstacle_range) + radius
    for r, ovx, ovy in obstacles:
        if math.hypot(px - r[0], py - r[1]) - r[6] > reach:
            continue
        d, nx, ny = rect_gap(px, py, r)
        g = d - radius
        if g < P.guard_range:
            half_planes.append((nx, ny, px, py, g, ovx, ovy))
        c = -(nx * ex + ny * ey)
        if speed <= 0.0 or g > P.obstacle_range or c <= 0.0:
            continue
        tx = ty = 0.0
        if math.hypot(ovx, ovy) > P.moving_speed:
            tx, ty = -ny, nx
            lean = tx * ex + ty * ey
            if lean < 0.0 or (lean == 0.0 and tx * ey - ty * ex < 0.0):
                tx, ty = -tx, -ty
        k = speed * P.obstacle_gain * math.exp(-max(g, 0.0) / P.obstacle_reach) * c
        dvx += k * (nx + tx)
        dvy += k * (ny + ty)
    return dvx, dvy, half_planes


def apply_guards(vx: float, vy: float, px: float, py: float, half_planes: Sequence[Guard],
                 decel: float, gap: float) -> tuple[float, float]:
    """The velocity ``(vx, vy)`` projected onto each guard's half-plane in turn (module docstring).

    Args:
        vx: Desired x velocity, m/s.
        vy: Desired y velocity, m/s.
        px: The person's x now, m.
        py: Its y now, m.
        half_planes: From :func:`steering` (at an earlier position: the gap is carried along).
        decel: Braking deceleration :math:`a_g`, m/s^2.
        gap: Stopping gap :math:`g_s`, m.
    """
    for nx, ny, x0, y0, g0, ox, oy in half_planes:
        g = g0 + nx * (px - x0) + ny * (py - y0)
        lo = ox * nx + oy * ny - math.sqrt(2.0 * decel * max(0.0, g - gap))
        vn = vx * nx + vy * ny
        if vn < lo:
            vx += (lo - vn) * nx
            vy += (lo - vn) * ny
    return vx, vy
