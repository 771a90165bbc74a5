"""The baseline's touchscreen in the simulator: the person enters which table and end, after a delay.

Without the sensor network's context the robot cannot anticipate the pickup; the person walks to
the robot's touchscreen and enters the table and side. :class:`TouchscreenModel` stands for that
interaction: once a person stands in the pickup area and has chosen, their entry becomes
available ``touchscreen_delay`` seconds later (``BaselineConfig.touchscreen_delay``), optionally
with a uniform jitter drawn from a seeded generator. The entry's ``side`` is the end the *robot*
takes, as in Algorithm 2 (``s``): the opposite of the end the person holds.

:func:`connect_touchscreen` drives the model from the simulated co-carrier's intent and hands its
entry to the robot backend (``robot.touchscreen_input()``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from typing import Any, Protocol

import numpy as np

__all__ = ["TOUCHSCREEN_RATE", "TouchscreenModel", "TouchscreenPerson", "TouchscreenWorld", "connect_touchscreen"]

TOUCHSCREEN_RATE = 20.0
"""Updates per simulated second of the simulated touchscreen (a person's input needs no physics
rate)."""

_RESET_STATES = ("approach", "idle", "done")
"""Co-carrier states in which it is on its way to the next table: the old entry is cleared."""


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
        self._entry: dict[str, Any] | None = None

    def reset(self) -> None:
        """Forgets the current entry (next table)."""
        self._arrived_at = None
        self._entry = None

    def update(self, t: float, person_in_area: bool, table_id: str | None,
               person_side: int | None) -> dict[str, Any] | None:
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


class TouchscreenPerson(Protocol):
    """The person who enters the choice (the simulated co-carrier)."""

    table_length: float

    def intent(self) -> dict[str, Any]:
        """``state``, ``table`` and ``side`` (the end the person holds) of the person's plan."""
        ...

    def table_pose(self, table_id: str) -> np.ndarray:
        """The table's pose in the person's frame of it (continuous yaw)."""
        ...


class TouchscreenWorld(Protocol):
    """What the touchscreen needs of the simulated world (:class:`~anticipate.sim.world.SimWorld`)."""

    @property
    def time(self) -> float: ...

    @property
    def object_bodies(self) -> Mapping[str, int]: ...

    def add_step_hook(self, fn: Callable[[float], None], rate: float | None = None) -> None: ...


def connect_touchscreen(world: TouchscreenWorld, person: TouchscreenPerson, delay: float,
                        connect: Callable[[Callable[[], dict[str, Any] | None]], None]) -> TouchscreenModel:
    """Enters ``person``'s choice (table, the robot's end) ``delay`` s after it stands at its end
    of the table (state ``wait``), and connects the entry to the robot.

    Args:
        world: The simulated lab (its clock, tables and step hooks).
        person: The co-carrier.
        delay: The touchscreen delay, s.
        connect: The robot backend's ``set_touchscreen``.

    Returns:
        The touchscreen model.
    """
    model = TouchscreenModel(delay)
    entry: dict[str, Any] = {"value": None}

    def step(dt: float) -> None:
        intent = person.intent()
        if intent["state"] in _RESET_STATES:
            model.reset()
            entry["value"] = None
            return
        standing = intent["state"] == "wait"
        value = model.update(world.time, standing, intent["table"], intent["side"])
        if value is not None and value.get("table") in world.object_bodies:
            # The person points at the robot's end: "side" is in the person's frame of the table
            # (its continuous yaw), which a perceived table (theta folded to [0, pi)) may have
            # turned half a turn: the end goes out as a point of the map.
            pose = np.asarray(person.table_pose(value["table"]), dtype=float)
            half = 0.5 * person.table_length * int(value["side"])
            value["end_xy"] = [float(pose[0] + half * math.cos(pose[2])),
                               float(pose[1] + half * math.sin(pose[2]))]
        entry["value"] = value

    world.add_step_hook(step, rate=TOUCHSCREEN_RATE)
    connect(lambda: None if entry["value"] is None else dict(entry["value"]))
    return model
