"""The baseline's touchscreen (SPEC section 5): the person enters which table and side, after a delay.

Without the sensor network's context the robot cannot anticipate the pickup; the person walks to
the robot's touchscreen and enters the table and side. The model below stands for that interaction:
once a person stands in the pickup area and has chosen, their entry becomes available
``touchscreen_delay`` seconds later (``BaselineConfig.touchscreen_delay``), optionally with a
uniform jitter drawn from a seeded generator.

The entry's ``side`` is the end the *robot* takes, as in Algorithm 2 (``s``): the opposite of
the end the person holds. Pure: numpy only.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["TouchscreenModel"]


class TouchscreenModel:
    """A person who enters (table, side) on the touchscreen ``delay`` s after reaching the area.

    Args:
        delay: Seconds from the person standing in the pickup area to the entry.
        rng: Seeded generator for the jitter (unused when ``jitter`` is 0).
        jitter: Half-width of a uniform jitter added to ``delay``, s.
    """

    def __init__(self, delay: float, rng: np.random.Generator | None = None,
                 jitter: float = 0.0) -> None:
        if not (math.isfinite(delay) and delay >= 0.0):
            raise ValueError(f"delay must be a finite number >= 0, got {delay!r}")
        if not (math.isfinite(jitter) and jitter >= 0.0):
            raise ValueError(f"jitter must be a finite number >= 0, got {jitter!r}")
        self.delay = float(delay)
        self.jitter = float(jitter)
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self._arrived_at: float | None = None
        self._effective_delay = self.delay
        self._entry: dict | None = None

    def reset(self) -> None:
        """Forgets the current entry (next table)."""
        self._arrived_at = None
        self._entry = None

    def update(self, t: float, person_in_area: bool, table_id: str | None,
               person_side: int | None) -> dict | None:
        """Advances the model; returns the entry once it is made.

        Args:
            t: Current time, s.
            person_in_area: The person stands in the pickup area.
            table_id: The table the person chose (None while undecided).
            person_side: The end the person holds: +1 the table's +x end, -1 its -x end.

        Returns:
            ``{"table": table_id, "side": robot_side}`` once entered, else None. The entry stays
            until :meth:`reset`.
        """
        if self._entry is not None:
            return dict(self._entry)
        if not person_in_area or table_id is None or person_side not in (1, -1):
            self._arrived_at = None
            return None
        if self._arrived_at is None:
            self._arrived_at = float(t)
            extra = self.rng.uniform(-self.jitter, self.jitter) if self.jitter > 0 else 0.0
            self._effective_delay = max(0.0, self.delay + extra)
        if t - self._arrived_at >= self._effective_delay:
            self._entry = {"table": table_id, "side": -int(person_side)}
            return dict(self._entry)
        return None
