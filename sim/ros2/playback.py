"""A received ``trajectory_msgs/JointTrajectory`` as the simulator's arm motion player wants it."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["PlaybackTrajectory"]


class PlaybackTrajectory:
    """A received ``JointTrajectory`` as the sim's arm motion player wants it.

    Positions are interpolated linearly between the points (the backend samples its jerk-limited
    plans every ``behaviour.trajectory_sample_period``, so this follows them closely) from the
    current positions at ``t = 0`` when the first point is later than 0, and held after the last
    one; the velocity is the slope of the segment (zero after the end).

    Args:
        joint_names: Joint names, one per column.
        start: Current positions ``(J,)``.
        positions: ``(P, J)`` points.
        times: ``(P,)`` times from start, s (non-decreasing).

    Raises:
        ValueError: Not one time per point.
    """

    def __init__(self, joint_names: Sequence[str], start: np.ndarray, positions: np.ndarray,
                 times: np.ndarray) -> None:
        self.joint_names = list(joint_names)
        pos = np.asarray(positions, dtype=float).reshape(-1, len(self.joint_names))
        t = np.maximum.accumulate(np.maximum(np.asarray(times, dtype=float).reshape(-1), 0.0))
        if t.size != pos.shape[0]:
            raise ValueError("one time per trajectory point is needed")
        if t[0] > 1e-9:
            t = np.concatenate([[0.0], t])
            pos = np.vstack([np.asarray(start, dtype=float).reshape(1, -1), pos])
        self._t, self._q = t, pos
        self.duration = float(t[-1])

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q, qd)`` at ``t`` s from the start."""
        tt, q = self._t, self._q
        if t >= tt[-1] or tt.size == 1:
            return q[-1].copy(), np.zeros(q.shape[1])
        t = max(t, 0.0)
        i = int(np.searchsorted(tt, t, side="right")) - 1
        i = min(max(i, 0), tt.size - 2)
        span = tt[i + 1] - tt[i]
        if span <= 1e-9:
            return q[i + 1].copy(), np.zeros(q.shape[1])
        a = (t - tt[i]) / span
        return q[i] + a * (q[i + 1] - q[i]), (q[i + 1] - q[i]) / span
