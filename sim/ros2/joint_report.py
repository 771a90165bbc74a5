"""The simulated robot's joints as a real driver would report them on ``joint_states``.

Base joints (:data:`~anticipate.sim.robot_body.BASE_JOINTS`, the planar joints that move the
simulated base) are left out: a real robot's base is not a joint. The fingers are reported as a
rigid grasp's driver would:

- the sim models a grasp as a rigid attachment, and its position-controlled fingers keep
  jittering against it, which a real gripper stalled on an object does not: while the sim holds
  an object, the fingers are reported where they stopped on it, not moving, until it lets go;
- the sim holds an object only through that attachment: fingers that closed and settled without
  one (one finger on a backrest), or whose attachment broke (a slip), hold nothing in the model
  although they may stand apart on the object. A force-closed gripper holding nothing closes
  fully: it is reported closed, so the backend sees what the in-process one does.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from anticipate.robot.ros2.config import Ros2Config
from anticipate.sim.robot_body import BASE_JOINTS

if TYPE_CHECKING:  # the simulated robot's module loads pybullet: only its type is needed here
    from anticipate.sim.robot import SimRobot

__all__ = ["JointReport"]


class JointReport:
    """Turns the simulated joints into the reported joint states.

    Args:
        ros: Gripper joint names and the closed finger position.
    """

    def __init__(self, ros: Ros2Config) -> None:
        self.ros = ros
        self._finger_hold: dict[str, dict[str, float]] = {}

    def report(self, sim: SimRobot) -> tuple[dict[str, float], dict[str, float]]:
        """``(positions, velocities)`` by joint name as the driver reports them now."""
        pos = sim.joint_positions()
        vel = sim.joint_velocities()
        for name in BASE_JOINTS:
            pos.pop(name, None)
            vel.pop(name, None)
        for arm in sim.arms:
            names = [n for n in self.ros.joints.grippers.get(arm, []) if n in pos]
            if sim.grasp_detected(arm):
                held = self._finger_hold.setdefault(arm, {n: pos[n] for n in names})
                for n in names:
                    pos[n], vel[n] = held.get(n, pos[n]), 0.0
            else:
                self._finger_hold.pop(arm, None)
                if sim.gripper_commanded_closed(arm) and (sim.grasp_slipped(arm)
                                                         or sim.gripper_settled(arm)):
                    for n in names:
                        pos[n], vel[n] = self.ros.joints.gripper_closed, 0.0
        return pos, vel
