"""Scene-model faults: what the perception service hands the robot is wrong for a while.

:class:`SceneFaults` wraps the robot backend's scene source
(:attr:`anticipate.sim.backend.PyBulletRobot.scene_source`, the sensor network's output), so that
every reader of ``robot.scene_model()`` (the tree's leaves, the furniture-aware navigator) gets the
faulty model; nothing in the tree changes. Each fault has a window of simulated time:

- :meth:`SceneFaults.drop_persons`: the model has no person tracks;
- :meth:`SceneFaults.offset_object`: one object's estimate is moved and turned;
- :meth:`SceneFaults.delay`: the model handed out is the one of ``delay`` seconds before (the
  wrapper keeps the models it sampled at :data:`DELAY_SAMPLE_RATE`).

Each counts the reads it changed (``dropped_reads``, ``offset_reads``, ``delayed_reads``): a fault
that changed no read did not take effect.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from anticipate.scene import SceneModel

__all__ = ["DELAY_SAMPLE_RATE", "SceneFaults"]

DELAY_SAMPLE_RATE = 60.0
"""Models sampled per simulated second for :meth:`SceneFaults.delay` (the delay's resolution)."""


class SceneFaults:
    """A scene source with faults in windows of simulated time (see the module docstring).

    Args:
        source: The scene source it wraps (``() -> SceneModel``).
        clock: The simulated time (``() -> float``).

    Attributes:
        dropped_reads: Reads whose person tracks were dropped (there were some).
        offset_reads: Reads with the object moved (it was in the model).
        delayed_reads: Reads handed a model older than the current one by at least 90 % of the delay.
    """

    def __init__(self, source: Callable[[], SceneModel], clock: Callable[[], float]) -> None:
        self.source = source
        self.clock = clock
        self.dropped_reads = 0
        self.offset_reads = 0
        self.delayed_reads = 0
        self._drop: tuple[float, float] | None = None
        self._offset: tuple[str, float, float, np.ndarray] | None = None
        self._delay: tuple[float, float, float] | None = None
        self._buffer: deque[tuple[float, SceneModel]] = deque()
        self._next_sample = -math.inf

    @classmethod
    def install(cls, robot, world) -> SceneFaults:
        """Wraps ``robot.scene_source`` (a :class:`~anticipate.sim.backend.PyBulletRobot`) and
        samples it with a step hook of ``world`` while a delay is due."""
        faults = cls(robot.scene_source or (lambda: SceneModel(stamp=world.time)), lambda: float(world.time))
        robot.scene_source = faults
        world.add_step_hook(faults.step_hook)
        return faults

    # ---- the faults ------------------------------------------------------------------------------
    def drop_persons(self, start: float, duration: float) -> None:
        """No person tracks in ``[start, start + duration)``."""
        self._drop = (float(start), float(start) + float(duration))

    def offset_object(self, object_id: str, start: float, duration: float, offset_xy, offset_yaw: float) -> None:
        """``object_id``'s pose moved by ``offset_xy`` (map, m) and turned by ``offset_yaw`` (rad)
        in ``[start, start + duration)``."""
        d = np.array([float(offset_xy[0]), float(offset_xy[1]), float(offset_yaw)])
        self._offset = (str(object_id), float(start), float(start) + float(duration), d)

    def delay(self, start: float, delay: float, duration: float = math.inf) -> None:
        """From ``start`` on (for ``duration``), the model of ``delay`` seconds before."""
        self._delay = (float(start), float(delay), float(start) + float(duration))

    # ---- running ---------------------------------------------------------------------------------
    def step_hook(self, dt: float) -> None:
        """Samples the wrapped source for a delay that is due (or about to be)."""
        if self._delay is None:
            return
        start, delay, end = self._delay
        now = self.clock()
        if now < start - delay - 1e-9 or now >= end or now + 1e-9 < self._next_sample:
            return
        self._next_sample = now + 1.0 / DELAY_SAMPLE_RATE
        self._buffer.append((now, self.source()))
        while len(self._buffer) > 1 and self._buffer[1][0] <= now - delay + 1e-9:
            self._buffer.popleft()

    def __call__(self) -> SceneModel:
        now = self.clock()
        model = self.source()
        if self._delay is not None:
            start, delay, end = self._delay
            if start <= now < end and self._buffer:
                old = self._buffer[0][1]
                if model.stamp - old.stamp >= 0.9 * delay:
                    self.delayed_reads += 1
                model = old
        if self._drop is not None and self._drop[0] <= now < self._drop[1] and model.persons:
            self.dropped_reads += 1
            model = replace(model, persons=[])
        if self._offset is not None:
            object_id, start, end, d = self._offset
            if start <= now < end and model.object(object_id) is not None:
                self.offset_reads += 1
                model = model.with_objects([replace(o, pose=o.pose + d) if o.object_id == object_id else o
                                            for o in model.objects])
        return model
