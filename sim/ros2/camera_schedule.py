"""When the bridge renders a head-camera frame: a pure policy, testable without PyBullet or ROS.

A render is expensive (see ``docs/ros2.md``), and onboard perception uses frames taken standing,
so frames are rendered only while the base and the head stand still: :attr:`HeadCameraSchedule.settle`
s after the robot stopped, then at most once a ``period`` while the view (base pose, head and arm
joints) changed since the last frame, and every :attr:`HeadCameraSchedule.keepalive` s otherwise
(a real head camera streams, and a behavior that stopped without moving waits for a frame taken
after that instant). The view changed when the base moved more than 2 cm or 0.02 rad (above the
localisation estimate's jitter while standing), or a joint more than 0.01 rad.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["HeadCameraSchedule"]


class HeadCameraSchedule:
    """The head camera's render schedule.

    Args:
        period: Seconds between frames while the view changes (inf: never render).
        settle: Seconds the robot must stand still before a frame is rendered.
        keepalive: Seconds between frames while nothing of the robot moves.
    """

    def __init__(self, period: float, settle: float = 0.1, keepalive: float = 1.0) -> None:
        self.period = period
        self.settle = settle
        self.keepalive = keepalive
        self._due = 0.0
        self._still_since: float | None = None
        self._last_view: np.ndarray | None = None
        self._last_render = -math.inf

    def due(self, now: float, still: Callable[[], bool], view: Callable[[], np.ndarray]) -> bool:
        """Whether to render a frame at simulated time ``now``; True books the frame.

        Args:
            now: Simulated time, s.
            still: Returns whether the base and the head stand still.
            view: Returns the view ``(x, y, theta, joint positions...)``.

        Both are called only when needed.
        """
        if not math.isfinite(self.period):
            return False
        if not still():
            self._still_since = None
            return False
        if self._still_since is None:
            self._still_since = now
            self._due = now + self.settle
            self._last_view = None  # a new standpoint: render once settled
        if now + 1e-9 < self._due:
            return False
        current = view()
        last = self._last_view
        changed = last is None or last.shape != current.shape
        if not changed and last is not None:
            delta = np.abs(current - last)
            delta[2] = abs(math.remainder(current[2] - last[2], 2.0 * math.pi))
            changed = bool(np.max(delta[:3]) > 0.02 or np.max(delta[3:], initial=0.0) > 0.01)
        if not changed and now - self._last_render < self.keepalive:
            return False
        self._last_view, self._last_render = current, now
        self._due = now + self.period
        return True
