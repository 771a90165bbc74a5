"""Randomized approach trials of the speed-and-separation guard (hypothesis, issue 16 item 4).

In each trial a person walks straight at the robot (at its current position, whatever it does) at
up to 2.5 m/s from a random bearing and distance; the robot's planner drives the kinematic base
toward a goal behind the person, and every control period (one tree tick) its command passes
through :meth:`SeparationGuard.limit` with what the robot believes: the person's sensor-network
track only (the person is hidden from any laser), updated at the network's rate with a bounded
position error and the true velocity, and a localization off by a bounded error. The guard's
command reaches the base after a random latency within the configured one; the base follows it
at its acceleration limit. Both motions are integrated step by step here, with no use of the
guard's formula: the check is only that the robot's base stands when the person's body first
touches its footprint.
"""

from __future__ import annotations

import math
from collections import deque

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from anticipate.config import Config, apply_overrides
from anticipate.robot.separation import SeparationGuard
from anticipate.scene import NUM_KEYPOINTS, Person

ROBOT_RADIUS = 0.27
PERSON_RADIUS = 0.25
STEP = 0.01
SENSOR_PERIOD = 1.0 / 15.0
RING = np.stack([np.cos(np.linspace(0, 2 * np.pi, NUM_KEYPOINTS, endpoint=False)),
                 np.sin(np.linspace(0, 2 * np.pi, NUM_KEYPOINTS, endpoint=False))], axis=1) * PERSON_RADIUS


def _track(xy: tuple[float, float], velocity: tuple[float, float], stamp: float, sigma: float) -> Person:
    kp = np.zeros((NUM_KEYPOINTS, 3))
    kp[:, :2] = RING + np.asarray(xy)
    kp[:, 2] = 1.0
    return Person(track_id=1, keypoints=kp, velocity=np.array([velocity[0], velocity[1], 0.0]), stamp=stamp,
                  position_cov=np.eye(3) * sigma * sigma)


def approach_trial(*, speed: float, bearing: float, distance: float, goal_offset: float, cruise: float,
                   deceleration: float, backend_delay: float, latency_fraction: float, track_sigma: float,
                   track_error_angle: float, pose_sigma: float, pose_error_angle: float,
                   enabled: bool = True) -> tuple[bool, float]:
    """One trial: ``(contact happened, the robot's speed at the first contact)``."""
    config = apply_overrides(Config(), {"robot": {"max_lin_acc": deceleration},
                                        "separation": {"backend_delay": backend_delay, "enabled": enabled}})
    guard = SeparationGuard.from_config(config, ROBOT_RADIUS)
    period = 1.0 / config.tree.tick_rate
    latency = latency_fraction * backend_delay
    # the robot at the origin facing +x; the person at (distance, bearing) from it
    rx, ry, th = 0.0, 0.0, 0.0
    px, py = distance * math.cos(bearing), distance * math.sin(bearing)
    ux, uy = px / distance, py / distance
    gx, gy = px + 2.0 * ux - goal_offset * uy, py + 2.0 * uy + goal_offset * ux
    th = math.atan2(gy, gx)
    vx = vy = 0.0  # the base's velocity in base_link (what its controller tracks)
    target = (0.0, 0.0, 0.0)
    pipeline: deque[tuple[float, tuple[float, float, float]]] = deque()
    pose_error = (2.0 * pose_sigma * math.cos(pose_error_angle), 2.0 * pose_sigma * math.sin(pose_error_angle))
    track: Person | None = None
    next_sensor = next_tick = 0.0
    t, t_end = 0.0, distance / speed + 3.0
    while t < t_end:
        # the person walks at `speed` straight at the robot's centre
        dx, dy = rx - px, ry - py
        gap = math.hypot(dx, dy)
        pvx, pvy = speed * dx / gap, speed * dy / gap
        if t >= next_sensor - 1e-9:  # the sensor network's track: position error within 2 sigma
            err = 2.0 * track_sigma
            track = _track((px + err * math.cos(track_error_angle), py + err * math.sin(track_error_angle)),
                           (pvx, pvy), t, track_sigma)
            next_sensor += SENSOR_PERIOD
        if t >= next_tick - 1e-9:  # a tick: the planner's command through the guard
            to_goal = math.hypot(gx - rx, gy - ry)
            v = min(cruise, math.sqrt(2.0 * 0.5 * deceleration * max(to_goal - 0.05, 0.0)))
            mx, my = (gx - rx) / max(to_goal, 1e-9) * v, (gy - ry) / max(to_goal, 1e-9) * v
            believed = (rx + pose_error[0], ry + pose_error[1], th)
            c, s = math.cos(th), math.sin(th)
            cmd = (c * mx + s * my, -s * mx + c * my, 0.0)
            assert track is not None
            out = guard.limit(cmd, t, believed, np.eye(3) * pose_sigma * pose_sigma, [track])
            pipeline.append((t + latency, (float(out[0]), float(out[1]), float(out[2]))))
            next_tick += period
        while pipeline and pipeline[0][0] <= t + 1e-9:
            target = pipeline.popleft()[1]
        # the base: toward the target at its acceleration limit (constant acceleration per step)
        ex, ey = target[0] - vx, target[1] - vy
        change = math.hypot(ex, ey)
        step = deceleration * STEP
        if change > step:
            ex, ey = ex * step / change, ey * step / change
        nvx, nvy = vx + ex, vy + ey
        c, s = math.cos(th), math.sin(th)
        avx, avy = 0.5 * (vx + nvx), 0.5 * (vy + nvy)
        rx += (c * avx - s * avy) * STEP
        ry += (s * avx + c * avy) * STEP
        vx, vy = nvx, nvy
        step_len = min(speed * STEP, max(gap - 1e-6, 0.0))
        px += pvx / speed * step_len
        py += pvy / speed * step_len
        t += STEP
        if math.hypot(rx - px, ry - py) < ROBOT_RADIUS + PERSON_RADIUS:
            return True, math.hypot(vx, vy)
    return False, math.hypot(vx, vy)


TRIAL = dict(
    speed=st.floats(0.5, 2.5),
    bearing=st.floats(-math.pi, math.pi),
    distance=st.floats(1.4, 6.0),
    goal_offset=st.floats(-1.0, 1.0),
    cruise=st.floats(0.3, 1.0),
    deceleration=st.floats(0.5, 2.0),
    backend_delay=st.floats(0.0, 0.2),
    latency_fraction=st.floats(0.0, 1.0),
    track_sigma=st.floats(0.0, 0.05),
    track_error_angle=st.floats(-math.pi, math.pi),
    pose_sigma=st.floats(0.0, 0.03),
    pose_error_angle=st.floats(-math.pi, math.pi),
)


@settings(max_examples=1000, derandomize=True, deadline=None)
@given(**TRIAL)
def test_the_robot_stands_before_a_walking_person_touches_it(**trial):
    contact, robot_speed = approach_trial(**trial)
    assert contact, "the person walks at the robot until they touch it"
    assert robot_speed == 0.0, f"the base still moved at {robot_speed:.3f} m/s at the contact"


def test_without_the_guard_the_check_sees_a_moving_contact():
    """The check has teeth: the same trial without the guard touches a moving base."""
    contact, robot_speed = approach_trial(
        speed=1.6, bearing=0.0, distance=4.0, goal_offset=0.0, cruise=0.8, deceleration=1.0,
        backend_delay=0.1, latency_fraction=1.0, track_sigma=0.02, track_error_angle=0.0,
        pose_sigma=0.01, pose_error_angle=0.0, enabled=False)
    assert contact and robot_speed > 0.5
