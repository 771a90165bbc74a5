"""The action handles of the PyBullet backend: navigation, arm motion, gripper and head.

Each wraps what the simulated robot is doing and answers :meth:`status` without blocking; the
backend's :meth:`~anticipate.sim.backend.PyBulletRobot.spin` moves the simulation on in between.
An action that ends as soon as it is asked (a bad goal, nothing to move) is an
:class:`anticipate.robot.interface.FinishedHandle`.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np
from numpy.typing import ArrayLike

from anticipate.control.navigator_protocol import NavigatorProtocol
from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus, NavigationHandle
from anticipate.sim.robot import SimRobot
from anticipate.sim.robot_arms import ArmMotion

__all__ = ["SimNavigationHandle", "ArmMotionHandle", "GripperHandle", "HeadHandle"]

_MOTION_STATES = {"running": ActionState.RUNNING, "succeeded": ActionState.SUCCEEDED,
                  "failed": ActionState.FAILED, "cancelled": ActionState.CANCELLED}


class SimNavigationHandle(NavigationHandle):
    """A navigation the backend's navigator runs; its status freezes when it ends.

    Args:
        navigator: The navigator driving to the goal.
        on_cancel: Called with this handle when it is cancelled while the navigation runs (the
            backend stops the base and forgets the navigation).
    """

    def __init__(self, navigator: NavigatorProtocol,
                 on_cancel: Callable[[SimNavigationHandle], None]) -> None:
        self._navigator = navigator
        self._on_cancel = on_cancel
        self._final: ActionStatus | None = None

    def status(self) -> ActionStatus:
        """The navigator's status, or the final one once the navigation ended."""
        if self._final is not None:
            return self._final
        return self._navigator.status()

    def cancel(self) -> None:
        """Cancels the navigation (no-op once it ended)."""
        if self._final is None and not self._navigator.status().state.done:
            self._navigator.cancel()
            self._on_cancel(self)
        self.freeze()

    def freeze(self, status: ActionStatus | None = None) -> None:
        """Fixes the final status (``status``, default the navigator's now); later calls keep the
        first."""
        if self._final is None:
            self._final = status or self._navigator.status()

    def update_goal(self, goal: ArrayLike) -> None:
        """Moves the goal of this navigation (ignored once it ended or for a bad goal)."""
        target = np.asarray(goal, dtype=float)
        if self._final is None and target.shape == (3,) and np.all(np.isfinite(target)):
            self._navigator.update_goal(target)


class ArmMotionHandle(ActionHandle):
    """An arm motion the simulated robot plays (failure ``did_not_converge``)."""

    def __init__(self, robot: SimRobot, motion: ArmMotion) -> None:
        self._robot = robot
        self._motion = motion

    def status(self) -> ActionStatus:
        """The motion's state and progress."""
        m = self._motion
        failure = "did_not_converge" if m.state == "failed" else None
        return ActionStatus(_MOTION_STATES[m.state], m.progress, m.message, failure)

    def cancel(self) -> None:
        """Stops the motion; the joints hold where they are."""
        self._robot.cancel_motion(self._motion)

    @property
    def duration(self) -> float:
        """The trajectory's duration, s."""
        return self._motion.trajectory.duration


class _TimedWait(ActionHandle):
    """A wait for the simulated robot to reach something, cancellable, failing after a timeout.

    Args:
        robot: The simulated robot.
        start: Simulated time of the command.
        timeout: Seconds after which the wait fails.
    """

    def __init__(self, robot: SimRobot, start: float, timeout: float) -> None:
        self._robot = robot
        self._start = start
        self._timeout = timeout
        self._cancelled = False

    def _timed_out(self) -> bool:
        return self._robot.time - self._start > self._timeout

    def cancel(self) -> None:
        """Stops waiting (the robot keeps its command)."""
        self._cancelled = True


class GripperHandle(_TimedWait):
    """Open or close of one or more grippers: done when the fingers stopped (failure
    ``gripper_timeout`` after ``timeout`` seconds).

    Args:
        robot: The simulated robot.
        arms: The grippers' arms.
        closed: Whether they were commanded to close.
        start: Simulated time of the command.
        timeout: Seconds after which still-moving fingers fail.
    """

    def __init__(self, robot: SimRobot, arms: Sequence[str], closed: bool, start: float,
                 timeout: float = 3.0) -> None:
        super().__init__(robot, start, timeout)
        self._arms = list(arms)
        self._closed = closed

    def status(self) -> ActionStatus:
        """SUCCEEDED once every gripper settled (the message names the arms holding something)."""
        if self._cancelled:
            return ActionStatus(ActionState.CANCELLED, 0.0, "cancelled")
        settled = [self._robot.gripper_settled(a) for a in self._arms]
        if all(settled):
            held = [a for a in self._arms if self._robot.grasp_detected(a)]
            what = "closed" if self._closed else "open"
            msg = f"{what}; holding with {', '.join(held)}" if held else what
            return ActionStatus(ActionState.SUCCEEDED, 1.0, msg)
        if self._timed_out():
            return ActionStatus(ActionState.FAILED, 0.5, "fingers still moving", "gripper_timeout")
        return ActionStatus(ActionState.RUNNING, sum(settled) / len(settled), "moving")


class HeadHandle(_TimedWait):
    """A head look-at: done when both head joints are within ``tolerance`` of their targets
    (failure ``head_timeout`` after ``timeout`` seconds).

    Args:
        robot: The simulated robot.
        start: Simulated time of the command.
        tolerance: Joint error under which the head is there, rad.
        timeout: Seconds after which a head still off fails.
    """

    def __init__(self, robot: SimRobot, start: float, tolerance: float, timeout: float = 3.0) -> None:
        super().__init__(robot, start, timeout)
        self._tolerance = tolerance

    def status(self) -> ActionStatus:
        """SUCCEEDED once the head is within the tolerance."""
        if self._cancelled:
            return ActionStatus(ActionState.CANCELLED, 0.0, "cancelled")
        err = self._robot.head_error()
        if err < self._tolerance:
            return ActionStatus(ActionState.SUCCEEDED, 1.0, "looking at the point")
        if self._timed_out():
            return ActionStatus(ActionState.FAILED, 0.5, f"head {err:.3f} rad off", "head_timeout")
        return ActionStatus(ActionState.RUNNING, 0.5, f"head {err:.3f} rad off")
