"""The grippers of :class:`~anticipate.robot.ros2.backend.Ros2Robot`: open / close commands and
grasp detection from the finger joints.

Out: one trajectory point per gripper (fingers to ``joints.gripper_closed`` or ``gripper_open`` in
``behaviour.gripper_duration``), a ``control_msgs/FollowJointTrajectory`` goal on
``controllers.gripper[arm]`` (goal tolerance ``behaviour.gripper_tolerance`` unless
``controllers.goal_tolerance`` names the finger), or with ``controllers.interface: topic`` a
``trajectory_msgs/JointTrajectory`` on ``topics.gripper_trajectory[arm]`` (reliable QoS). In: the
finger positions and speeds of ``joint_states`` (see :mod:`~anticipate.robot.ros2.state`).

The command's handle is a :class:`~anticipate.robot.ros2.joint_goal.JointGoalHandle` that also
succeeds when the fingers stop (``stall_succeeds``), closing on an object or opening against
whatever they rest on; an unknown gripper is a :class:`~anticipate.robot.interface.FinishedHandle`
``FAILED`` ``bad_target``.

A grasp is detected when closing was commanded more than 0.3 s ago, every finger stands above
``gripper_closed + behaviour.grasp_min_opening`` and has moved slower than
``behaviour.grasp_stall_velocity`` for ``grasp_stall_time``; from then on it holds while the
fingers stay apart.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus, FinishedHandle
from anticipate.robot.ros2.controllers import gripper_controller
from anticipate.robot.ros2.joint_goal import JointGoalHandle

if TYPE_CHECKING:  # the backend owns the grippers: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["Grippers"]


class Grippers:
    """The robot's grippers.

    Args:
        robot: The backend (its config, lock, joint states and trajectory publishers).
    """

    def __init__(self, robot: Ros2Robot) -> None:
        self._robot = robot
        self._closed_since: dict[str, float | None] = {arm: None for arm in robot.arms}
        self._holding: dict[str, bool] = {arm: False for arm in robot.arms}

    def command(self, arms: Sequence[str], closed: bool) -> ActionHandle:
        """Opens or closes the grippers of ``arms``."""
        robot = self._robot
        j = robot.ros.joints
        target = j.gripper_closed if closed else j.gripper_open
        goals: dict[str, float] = {}
        sends = []
        for arm in arms:
            if arm not in j.grippers:
                return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, f"no gripper {arm!r}",
                                                   failure="bad_target"))
            names = list(j.grippers[arm])
            goals.update({n: target for n in names})
            sends.append((gripper_controller(arm), names))
            with robot._lock:
                self._closed_since[arm] = robot.now() if closed else None
                self._holding[arm] = False
        dur = robot.ros.behaviour.gripper_duration
        sent = [robot._send_trajectory(c, names, [[target] * len(names)], [dur]) for c, names in sends]
        # like a closing one, an opening gripper is done when its fingers stop (open, or against
        # whatever they rest on): the in-process backend judges both the same way
        return JointGoalHandle(robot, sends, goals, dur, goals=[g for g in sent if g is not None],
                               stall_succeeds=True,
                               what="gripper " + ("close" if closed else "open"),
                               tolerance=robot.ros.behaviour.gripper_tolerance)

    def grasp_detected(self, arm: str) -> bool:
        """Closing was commanded and the fingers stopped before closing fully; from then on the
        grasp holds while the fingers stay apart.

        The stall is asked for only once: a held object shakes the fingers while the base pushes
        or turns it, which is not a lost grasp; fingers that close past ``grasp_min_opening`` are.
        """
        robot = self._robot
        with robot._lock:
            since = self._closed_since.get(arm)
            names = robot.ros.joints.grippers.get(arm, [])
            positions = robot.subscriptions.joint_pos
            if since is None or not names or robot.now() - since < 0.3:
                return False
            if not all(n in positions for n in names):
                return False
            opening = min(positions[n] for n in names)
            apart = opening - robot.ros.joints.gripper_closed > robot.ros.behaviour.grasp_min_opening
            if not apart:
                self._holding[arm] = False
            elif not self._holding[arm]:
                self._holding[arm] = robot.subscriptions.joints_stalled(names)
            return self._holding[arm]
