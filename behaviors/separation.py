"""The speed-and-separation guard in the tree: a decorator that shows what the robot's guard does."""

from __future__ import annotations

from typing import Any

import py_trees
from py_trees.common import Status

from anticipate.robot.interface import RobotInterface
from anticipate.robot.separation import SeparationStatus

__all__ = ["SeparationMonitor", "separation_message"]


def separation_message(status: SeparationStatus) -> str:
    """One line for a guard status: ``clear``, ``limiting to 43% for track 3 at 1.20 m``,
    ``stopped for track 3 at 0.61 m (needs 0.95 m)``."""
    who = "" if status.nearest_track is None else f" for track {status.nearest_track} at {status.distance:.2f} m"
    if status.state == "stopped":
        return f"stopped{who}" + (f" (needs {status.required:.2f} m)" if who else "")
    if status.state == "limiting":
        return f"limiting to {100.0 * status.scale:.0f}%{who}"
    return "clear"


class SeparationMonitor(py_trees.decorators.Decorator):
    """Ticks its child and shows the robot's speed-and-separation guard as its feedback message.

    The guard itself lives in the backend (every base velocity passes through it,
    :meth:`~anticipate.robot.interface.RobotInterface.separation_status`); this node puts what it
    does into the tree's snapshots and tick recordings: ``clear``, ``limiting to 43% for track 3
    at 1.20 m``, ``stopped for track 3 at 0.61 m (needs 0.95 m)`` (:func:`separation_message`).

    Robot: ``separation_status()``.

    Status: the child's.

    Args:
        name: Node name.
        child: The subtree whose base motion the guard watches.
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour) -> None:
        super().__init__(name=name, child=child)
        self._robot: RobotInterface | None = None

    def setup(self, **kwargs: Any) -> None:
        """Takes ``robot`` from the tree's setup (without one the message stays empty)."""
        if kwargs.get("robot") is not None:
            self._robot = kwargs["robot"]

    def update(self) -> Status:
        if self._robot is not None:
            self.feedback_message = separation_message(self._robot.separation_status())
        return self.decorated.status
