"""What a backend needs of a navigation controller: the :class:`NavigatorProtocol`.

A backend that navigates by itself (the PyBullet backend; the ROS 2 backend without Nav2) owns
one navigator and drives it: :meth:`~NavigatorProtocol.start` on ``navigate_to``,
:meth:`~NavigatorProtocol.update` every control step (the returned twist goes to the base),
:meth:`~NavigatorProtocol.status` for the navigation's handle and
:meth:`~NavigatorProtocol.cancel` when it is cancelled. A navigator may also take the virtual
obstacle cloud of Algorithm 1 (``set_virtual_obstacles(points, stamp)``); the backend hands it
over when the navigator has that method.

Implementations: :class:`anticipate.control.direct_navigator.DirectGoalNavigator` (straight at
the goal) and :class:`anticipate.control.navigator.BackendNavigator` (the cost-map planner).
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

from numpy.typing import ArrayLike

from anticipate.robot.interface import ActionStatus, RobotState

__all__ = ["NavigatorProtocol"]


@runtime_checkable
class NavigatorProtocol(Protocol):
    """A navigation controller a backend drives (see the module docstring)."""

    def start(self, goal: ArrayLike, tolerance: float, yaw_tolerance: float) -> None:
        """Begins driving to ``goal`` ``(x, y, theta)`` in ``map``, within ``tolerance`` (m) and
        ``yaw_tolerance`` (rad)."""

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal of the running navigation."""

    def update(self, dt: float, state: RobotState) -> tuple[float, float, float]:
        """One control step of ``dt`` seconds: the base velocity ``(vx, vy, omega)`` in ``base_link``."""
        ...

    def status(self) -> ActionStatus:
        """Where the navigation is."""
        ...

    def cancel(self) -> None:
        """Stops the navigation (status CANCELLED)."""
