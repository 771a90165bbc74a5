"""Sensor faults: an external camera that gives NaN keypoints or dies, odometry that freezes; and
the probes that see what the base did about a stale state.

- :func:`busiest_camera`: the camera that has given the most keypoint views so far (the one whose
  loss matters most);
- :class:`CameraFault`: a camera fault of the sensor network
  (:meth:`anticipate.sim.sensor_network.SensorNetwork.set_camera_fault`) from an instant, for a
  while or for good, with the views the camera gave before and during it;
- odometry: the backend's :meth:`~anticipate.sim.backend.PyBulletRobot.simulate_localization_dropout`
  (the pose estimate stops refreshing: the robot's state turns stale after
  ``safety.stale_state_timeout``);
- :class:`BaseCommandProbe`: every velocity command the simulated base received, with its time;
- :class:`StaleProbe`: when the robot's state turned stale (older than
  ``safety.stale_state_timeout``), when the base's command was first zero from then on, and whether
  it stayed zero while stale.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["busiest_camera", "CameraFault", "BaseCommandProbe", "StaleProbe"]


def busiest_camera(sensors) -> str | None:
    """The camera of ``sensors`` (a :class:`~anticipate.sim.sensor_network.SensorNetwork`) with the
    most keypoint views so far (ties: the first in the scenario), None before any view."""
    counts = sensors.stats.keypoint_views
    names = [n for n in sensors.world.cameras if counts.get(n, 0) > 0]
    return max(names, key=lambda n: counts[n]) if names else None


class CameraFault:
    """A camera fault from ``start`` for ``duration`` seconds (``inf``: for good).

    Args:
        sensors: The sensor network.
        world: The simulated world (its clock and step hooks).
        camera: The camera.
        fault: ``dead`` or ``nan_keypoints``.
        duration: How long, s.

    Attributes:
        views_before: Keypoint views the camera had given when the fault began.
        nan_views: Views made NaN during the fault.
        views_during: Views the camera gave during the fault (a dead camera gives none).
        ended_at: When it ended (None: not yet, or for good).
    """

    def __init__(self, sensors, world, camera: str, fault: str, duration: float) -> None:
        self.sensors = sensors
        self.world = world
        self.camera = camera
        self.fault = fault
        self.start = float(world.time)
        self.end = self.start + float(duration)
        self.views_before = sensors.stats.keypoint_views.get(camera, 0)
        self._nan0 = sensors.stats.nan_views
        self.ended_at: float | None = None
        self._views_at_end: int | None = None
        self._nan_at_end = self._nan0
        sensors.set_camera_fault(camera, fault)
        if math.isfinite(self.end):
            world.add_step_hook(self._step)

    def _step(self, dt: float) -> None:
        if self.ended_at is None and self.world.time + 1e-9 >= self.end:
            self.sensors.set_camera_fault(self.camera, None)
            self.ended_at = float(self.world.time)
            self._views_at_end = self.sensors.stats.keypoint_views.get(self.camera, 0)
            self._nan_at_end = self.sensors.stats.nan_views

    @property
    def nan_views(self) -> int:
        end = self._nan_at_end if self.ended_at is not None else self.sensors.stats.nan_views
        return int(end - self._nan0)

    @property
    def views_during(self) -> int:
        now = (self._views_at_end if self._views_at_end is not None
               else self.sensors.stats.keypoint_views.get(self.camera, 0))
        return int(now - self.views_before)


class BaseCommandProbe:
    """Records the velocity commands the simulated base receives (``SimRobot.set_base_velocity``,
    after clipping): ``log`` holds ``(time, (vx, vy, omega))`` of every command that differs from
    the one before.

    Args:
        sim_robot: The :class:`~anticipate.sim.robot.SimRobot` (its method is wrapped).
        clock: The simulated time.
    """

    def __init__(self, sim_robot, clock: Callable[[], float]) -> None:
        self._inner = sim_robot.set_base_velocity
        self._clock = clock
        self.log: list[tuple[float, tuple[float, float, float]]] = [(clock(), (0.0, 0.0, 0.0))]
        sim_robot.set_base_velocity = self._set

    def _set(self, vx: float, vy: float, omega: float) -> np.ndarray:
        out = self._inner(vx, vy, omega)
        cmd = (float(out[0]), float(out[1]), float(out[2]))
        if cmd != self.log[-1][1]:
            self.log.append((self._clock(), cmd))
        return out

    def command_at(self, t: float) -> tuple[float, float, float]:
        """The command in force at ``t`` (the last one received at or before it)."""
        cmd = self.log[0][1]
        for when, c in self.log:
            if when > t + 1e-12:
                break
            cmd = c
        return cmd

    def first_zero_at_or_after(self, t: float) -> float | None:
        """When the command was first zero at or after ``t`` (``t`` itself when it was zero then)."""
        if not any(self.command_at(t)):
            return t
        for when, c in self.log:
            if when >= t and not any(c):
                return when
        return None

    def nonzero_between(self, t0: float, t1: float) -> bool:
        """A non-zero command was received in ``(t0, t1]``."""
        return any(t0 < when <= t1 and any(c) for when, c in self.log)


class StaleProbe:
    """When the robot's state turns stale and what the base's command did then.

    Args:
        lab: The simulated lab (its robot backend's ``state().pose_stamp`` and config).
        commands: The base's command probe.

    Attributes:
        stale_at: First instant the state was older than ``safety.stale_state_timeout`` (None: never).
        fresh_at: First instant after that it was fresh again (None: stale to the end).
    """

    def __init__(self, lab, commands: BaseCommandProbe) -> None:
        self.lab = lab
        self.commands = commands
        self.timeout = float(lab.config.safety.stale_state_timeout)
        self.stale_at: float | None = None
        self.fresh_at: float | None = None
        lab.world.add_step_hook(self._step)

    def _step(self, dt: float) -> None:
        if self.fresh_at is not None:
            return
        now = float(self.lab.world.time)
        stale = now - self.lab.robot.state().pose_stamp > self.timeout
        if stale and self.stale_at is None:
            self.stale_at = now
        elif not stale and self.stale_at is not None:
            self.fresh_at = now
            self.lab.world.remove_step_hook(self._step)

    def stale_to_stop(self) -> float | None:
        """From the state turning stale to the base's first zero command, s (None: never stale,
        or never stopped)."""
        if self.stale_at is None:
            return None
        zero = self.commands.first_zero_at_or_after(self.stale_at)
        return None if zero is None else zero - self.stale_at

    def held(self, end: float) -> bool:
        """Stale at some point, stopped, and no non-zero command from the stop until the state
        was fresh again (or ``end``)."""
        if self.stale_at is None:
            return False
        zero = self.commands.first_zero_at_or_after(self.stale_at)
        until = self.fresh_at if self.fresh_at is not None else end
        return zero is not None and not self.commands.nonzero_between(zero, until - 1e-9)
