"""Arm motion requests of :class:`~anticipate.robot.ros2.backend.Ros2Robot` as controller
trajectories.

Sent (out), one trajectory per arm controller involved with a zero header stamp ("start now"):
a ``control_msgs/FollowJointTrajectory`` goal on ``controllers.arm[arm]`` (the default), or a
``trajectory_msgs/JointTrajectory`` on ``topics.arm_trajectory[arm]`` (reliable QoS) with
``controllers.interface: topic``. The motion's handle is a
:class:`~anticipate.robot.ros2.joint_goal.JointGoalHandle`; a request refused before anything is
sent is a :class:`~anticipate.robot.interface.FinishedHandle` (``FAILED`` ``bad_target`` /
``ik_unreachable``, or ``SUCCEEDED`` when there is nothing to do).

- **Joint motions** are planned jerk-limited and synchronised over all arms by
  :class:`anticipate.control.trajectory.JointTrajectory` (ruckig; limits ``grasp.max_joint_*``;
  a given ``duration`` is a minimum) and sent as points every
  ``behaviour.trajectory_sample_period`` with positions and velocities. Without ruckig (or
  without joint states of every joint), one point at the end and the controller interpolates.
- **Cartesian paths** with :class:`~anticipate.robot.ros2.arm_kinematics.PerArmKinematics` are
  the dense chained IK of :class:`anticipate.control.trajectory.CartesianPath` (straight
  segments, jerk-limited timing), sampled the same way. With any other
  :class:`~anticipate.robot.ros2.arm_kinematics.ArmKinematics` (or when that path does not fit the
  robot's joints) each waypoint is solved by IK from the previous one and timed by its distance at
  ``speed`` (at least 0.2 s per waypoint), every arm's times scaled so that all arms finish
  together.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Protocol

import numpy as np

from anticipate.robot.interface import ActionHandle, ActionState, ActionStatus, FinishedHandle
from anticipate.robot.ros2.arm_kinematics import PerArmKinematics
from anticipate.robot.ros2.controllers import arm_controller
from anticipate.robot.ros2.joint_goal import JointGoalHandle
from anticipate.robot.ros2.trajectory_action import TrajectoryGoal

if TYPE_CHECKING:  # the backend calls these functions: a circular import otherwise
    from anticipate.robot.ros2.backend import Ros2Robot

__all__ = ["SampledMotion", "move_duration", "send_sampled", "joint_motion", "cartesian_motion"]


class SampledMotion(Protocol):
    """A planned motion over the flat vector of ``joint_names`` (what
    :mod:`anticipate.control.trajectory` plans)."""

    @property
    def joint_names(self) -> list[str]: ...

    @property
    def duration(self) -> float: ...

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(q, qd)`` at ``t`` s from the start."""



def move_duration(robot: Ros2Robot, targets: dict[str, float], duration: float | None,
                  minimum: float = 0.5) -> float:
    """``duration`` when it is a positive number, else the largest joint distance at
    ``behaviour.default_joint_speed`` (at least ``minimum``), s."""
    if duration is not None and math.isfinite(duration) and duration > 0:
        return float(duration)
    current = robot.subscriptions.joint_positions()
    delta = max((abs(current[n] - q) for n, q in targets.items() if n in current), default=1.0)
    return max(minimum, delta / robot.ros.behaviour.default_joint_speed)


def send_sampled(robot: Ros2Robot, plan: SampledMotion,
                 groups: list[tuple[str, list[str]]]) -> list[TrajectoryGoal]:
    """Samples ``plan`` every ``behaviour.trajectory_sample_period`` and sends one trajectory per
    ``(controller key, joint names)`` of ``groups``; the last point has zero velocity. Returns
    the action goals (none over topics)."""
    period = robot.ros.behaviour.trajectory_sample_period
    duration = max(float(plan.duration), 1e-3)
    times = np.append(np.arange(period, duration, period), duration)
    samples = [plan.sample(t) for t in times]
    index = {n: i for i, n in enumerate(plan.joint_names)}
    goals = []
    for controller, names in groups:
        cols = [index[n] for n in names]
        q = [[float(s[0][c]) for c in cols] for s in samples]
        qd = [[float(s[1][c]) if len(s[1]) else 0.0 for c in cols] for s in samples]
        qd[-1] = [0.0] * len(cols)
        goals.append(robot._send_trajectory(controller, names, q, times.tolist(), qd))
    return [g for g in goals if g is not None]


def joint_motion(robot: Ros2Robot, targets: Mapping[str, Sequence[float]],
                 duration: float | None = None) -> ActionHandle:
    """Sends the joint-space motion ``{arm: joint positions}`` (see the module docstring)."""
    goals: dict[str, float] = {}
    sends = []
    for arm, q_arm in targets.items():
        if arm not in robot.ros.joints.arms:
            return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, f"no arm {arm!r}",
                                               failure="bad_target"))
        q = np.asarray(q_arm, dtype=float).reshape(-1)
        names = robot.arm_joint_names(arm)
        if q.size != len(names) or not np.all(np.isfinite(q)):
            return FinishedHandle(ActionStatus(
                ActionState.FAILED, 0.0, f"arm {arm}: need {len(names)} finite positions",
                failure="bad_target"))
        goals.update(zip(names, q.tolist(), strict=False))
        sends.append((arm_controller(arm), names, q.tolist()))
    if not sends:
        return FinishedHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "nothing to move"))
    groups = [(t, n) for t, n, _ in sends]
    current = robot.subscriptions.joint_positions()
    plan = None
    if all(n in current for n in goals):
        try:  # jerk-limited and synchronised (ruckig), sampled for the controllers
            # local: control.trajectory loads ruckig and pinocchio, which are optional here
            from anticipate.control.trajectory import JointTrajectory as JointMotion
            from anticipate.control.trajectory import MotionLimits
            names = list(goals)
            plan = JointMotion(names, [current[n] for n in names], [goals[n] for n in names],
                               MotionLimits.from_config(robot.config.grasp), duration=duration)
        except (ImportError, ValueError) as exc:
            robot._warn("ruckig", f"no jerk-limited plan ({exc}): controller interpolation")
            plan = None
    sent: list[TrajectoryGoal | None]
    if plan is not None:
        sent = list(send_sampled(robot, plan, groups))
        dur = float(plan.duration)
    else:
        dur = move_duration(robot, goals, duration)
        sent = [robot._send_trajectory(c, names, [q_list], [dur]) for c, names, q_list in sends]
    return JointGoalHandle(robot, groups, goals, dur, goals=[g for g in sent if g is not None],
                           what="arm motion")


def cartesian_motion(robot: Ros2Robot, paths: Mapping[str, Sequence[np.ndarray]],
                     speed: float | None = None) -> ActionHandle:
    """Sends the Cartesian paths ``{arm: [T_1, T_2, ...]}`` (see the module docstring)."""
    kinematics = robot.kinematics
    if kinematics is None:
        return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, "no arm kinematics given to Ros2Robot",
                                           failure="ik_unreachable"))
    speed = robot.config.grasp.cartesian_speed if speed is None else float(speed)
    joints = robot.subscriptions.joint_positions()
    if isinstance(kinematics, PerArmKinematics):
        handle = _cartesian_with_control(robot, kinematics, paths, speed, joints)
        if handle is not None:
            return handle
    plans = []
    for arm, path in paths.items():
        names = robot.arm_joint_names(arm) if arm in robot.ros.joints.arms else []
        if not names or not all(n in joints for n in names):
            return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, f"arm {arm}: no joint state",
                                               failure="bad_target"))
        seed = np.array([joints[n] for n in names])
        prev_pos = np.asarray(kinematics.forward(arm, seed))[:3, 3]
        waypoints: list[list[float]] = []
        times: list[float] = []
        t = 0.0
        for i, target in enumerate(path):
            q = kinematics.inverse(arm, np.asarray(target, dtype=float), seed)
            if q is None:
                return FinishedHandle(ActionStatus(
                    ActionState.FAILED, 0.0, f"IK failed for {arm} arm at waypoint {i}",
                    failure="ik_unreachable"))
            pos = np.asarray(target)[:3, 3]
            t += max(float(np.linalg.norm(pos - prev_pos)) / max(speed, 1e-3), 0.2)
            waypoints.append(np.asarray(q, dtype=float).tolist())
            times.append(t)
            seed, prev_pos = np.asarray(q, dtype=float), pos
        if waypoints:
            plans.append((arm, names, waypoints, times))
    if not plans:
        return FinishedHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "empty path"))
    total = max(p[3][-1] for p in plans)
    goals: dict[str, float] = {}
    sent = []
    for arm, names, waypoints, times in plans:
        scale = total / times[-1]  # all arms finish together
        sent.append(robot._send_trajectory(arm_controller(arm), names, waypoints,
                                           [tt * scale for tt in times]))
        goals.update(zip(names, waypoints[-1], strict=False))
    return JointGoalHandle(robot, [(arm_controller(a), n) for a, n, _, _ in plans], goals, total,
                           goals=[g for g in sent if g is not None], what="Cartesian path")


def _cartesian_with_control(robot: Ros2Robot, kinematics: PerArmKinematics,
                            paths: Mapping[str, Sequence[np.ndarray]], speed: float,
                            joints: dict[str, float]) -> ActionHandle | None:
    """Dense chained IK + jerk-limited timing by ``anticipate.control.trajectory``; None when
    that module or the solvers do not fit (then the simple waypoint IK is used)."""
    try:
        # local: control.trajectory loads ruckig and pinocchio, which are optional here
        from anticipate.control.trajectory import CartesianPath, MotionLimits
    except ImportError:
        return None
    arm_joints = robot.ros.joints.arms
    q_start: dict[str, list[float]] = {}
    for arm in paths:
        names = arm_joints.get(arm)
        if names is None or not all(n in joints for n in names) or arm not in kinematics.solvers:
            return FinishedHandle(ActionStatus(
                ActionState.FAILED, 0.0, f"arm {arm}: no joint state or kinematics",
                failure="bad_target"))
        q_start[arm] = [joints[n] for n in names]
    try:
        path = CartesianPath(kinematics.solvers,
                             {a: [np.asarray(T, dtype=float) for T in p] for a, p in paths.items()},
                             q_start, MotionLimits.from_config(robot.config.grasp), speed=speed,
                             torso=kinematics.torso_lift(), gripper_symmetric=True)
    except (TypeError, ValueError, AttributeError, KeyError):
        return None
    if not path.ok:
        return FinishedHandle(ActionStatus(ActionState.FAILED, 0.0, path.message,
                                           failure=path.failure or "ik_unreachable"))
    if list(path.joint_names) != [n for a in path.arms for n in arm_joints[a]]:
        return None  # the solver's joint names differ from the robot's: use the simple path
    groups = [(arm_controller(a), list(arm_joints[a])) for a in path.arms]
    if path.duration <= 0:
        return FinishedHandle(ActionStatus(ActionState.SUCCEEDED, 1.0, "already there"))
    sent = send_sampled(robot, path, groups)
    goals = {n: float(q) for a in path.arms for n, q in zip(arm_joints[a], path.final[a], strict=False)}
    return JointGoalHandle(robot, groups, goals, float(path.duration), goals=sent,
                           what="Cartesian path")
