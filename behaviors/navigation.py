"""Navigation leaves: drive to a goal that a blackboard key holds, following it while it moves."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.common import RobotBehaviour
from anticipate.behaviors.ports import BlackboardKey, Port, ports
from anticipate.config import Config
from anticipate.geometry import angle_diff
from anticipate.robot.interface import ActionHandle, ActionState, NavigationHandle

__all__ = ["NavigateTo", "StopBase"]


@ports(Port("goal_key", BlackboardKey), Port("hold", bool), Port("tolerance", float, unit="m"))
class NavigateTo(RobotBehaviour):
    """Navigates to the pose in ``goal_key`` through the robot's anticipatory cost map.

    The goal is re-read on every tick: when it moved more than ``tree.goal_update_distance`` or
    turned more than ``tree.goal_update_yaw``, the running navigation gets the new goal
    (``handle.update_goal`` of a :class:`~anticipate.robot.interface.NavigationHandle`) or, where
    the backend cannot move a goal, is restarted. Replanning is the robot's navigator's.
    ``terminate`` cancels a navigation this leaf started (preemption).

    Blackboard: reads ``goal_key`` (``(x, y, theta)`` in ``map``; anything else counts as no goal).

    Robot: ``navigate_to(goal, tolerance=...)``, ``state().pose``; the handle's ``update_goal``,
    ``status``, ``cancel``.

    Status:
        * RUNNING: while driving, while the key is still empty, and (with ``hold``) at the goal.
        * SUCCESS: at the goal (never with ``hold``).
        * FAILURE: the navigator's failure name (``no_progress``, ``goal_in_collision``...;
          ``navigation_failed`` when it gives none), ``navigation_cancelled`` when the robot
          cancelled it.

    Args:
        name: Node name.
        goal_key: Blackboard key of the ``(x, y, theta)`` goal in ``map``.
        config: Config.
        hold: When True the leaf never succeeds: at the goal it stays RUNNING and drives again when
            the goal moves (for a Parallel whose other child decides when the approach is done).
        tolerance: Position tolerance, m (default ``nav.goal_tolerance``).
    """

    def __init__(self, name: str, goal_key: str, config: Config | None = None, hold: bool = False,
                 tolerance: float | None = None) -> None:
        super().__init__(name, config)
        self.goal_key = goal_key
        self.hold = hold
        self.tolerance = tolerance
        self._bb = self.bb((goal_key, Access.READ))
        self.handle: ActionHandle | None = None
        self._goal: NDArray[np.float64] | None = None
        self._arrived = False

    def initialise(self) -> None:
        super().initialise()
        self.handle = None
        self._goal = None
        self._arrived = False

    def _read_goal(self) -> NDArray[np.float64] | None:
        goal = self.get(self._bb, self.goal_key)
        if goal is None:
            return None
        goal = np.asarray(goal, dtype=float)
        if goal.shape != (3,) or not np.all(np.isfinite(goal)):
            return None
        return goal

    def _moved(self, goal: NDArray[np.float64]) -> bool:
        if self._goal is None:
            return True
        t = self.config.tree
        return (float(np.hypot(*(goal[:2] - self._goal[:2]))) > t.goal_update_distance
                or abs(angle_diff(goal[2], self._goal[2])) > t.goal_update_yaw)

    def _start(self, goal: NDArray[np.float64]) -> ActionHandle:
        if self.handle is not None and not self.handle.done:
            self.handle.cancel()
        self.handle = handle = self.robot.navigate_to(goal, tolerance=self.tolerance)
        self._goal = goal.copy()
        self._arrived = False
        return handle

    def update(self) -> Status:
        goal = self._read_goal()
        if goal is None:
            if self.handle is None or self._goal is None:
                self.feedback_message = f"waiting for a goal on {self.goal_key}"
                return Status.RUNNING
            goal = self._goal
        handle = self.handle
        if handle is None or (self._arrived and self._moved(goal)):
            handle = self._start(goal)
        elif self._moved(goal):
            if isinstance(handle, NavigationHandle) and not handle.done:
                handle.update_goal(goal)
                self._goal = goal.copy()
            else:
                handle = self._start(goal)
        status = handle.status()
        pose = self.robot.state().pose
        driving_to = self._goal
        assert driving_to is not None  # set with the handle
        dist = float(np.hypot(*(driving_to[:2] - pose[:2])))
        if status.state is ActionState.SUCCEEDED:
            self._arrived = True
            if self.hold:
                self.feedback_message = f"at the goal ({dist:.2f} m), following it"
                return Status.RUNNING
            self.feedback_message = "reached the goal"
            return Status.SUCCESS
        if status.state is ActionState.FAILED:
            return self.fail(status.failure or "navigation_failed",
                             status.message or f"navigation failed {dist:.1f} m from the goal")
        if status.state is ActionState.CANCELLED:
            return self.fail("navigation_cancelled", "the navigation was cancelled by the robot")
        self.feedback_message = f"{dist:.1f} m to goal"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.handle is not None and not self.handle.done:
            self.handle.cancel()
            self.feedback_message = "cancelled"
        self.handle = None


@ports()
class StopBase(RobotBehaviour):
    """Sends a zero base velocity.

    Robot: ``stop_base``.

    Status:
        * SUCCESS: at once.
    """

    def update(self) -> Status:
        self.robot.stop_base()
        self.feedback_message = "base stopped"
        return Status.SUCCESS
