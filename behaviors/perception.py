"""Perception leaves: re-align the base to the object and perceive its grasp poses onboard.

What the leaf needs from perception is a :class:`PerceivedObject`: the object's pose in
``base_link`` and one grasp pose per arm. Where it comes from is a *perceiver*, a callable
``(robot, target, config) -> PerceivedObject | str``, returning a reason (str) when it sees nothing:

- :func:`onboard_perception` (the default, the paper's): the head RGB-D frame through
  :func:`anticipate.perception.grasp.perceive_grasp`;
- :func:`scene_model_perception`: the sensor network's estimate of the object (the scene model)
  with grasp poses from the object's box; used by the scripted test world, which renders nothing,
  and usable as a fallback on a robot without a head camera.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from numpy.typing import ArrayLike, NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.ports import ports
from anticipate.config import Config
from anticipate.geometry import angle_diff, se2_compose, se2_inverse, wrap_angle
from anticipate.perception.grasp import perceive_grasp
from anticipate.robot.interface import RobotInterface
from anticipate.scene import ObjectClass, SceneObject

__all__ = ["PerceivedObject", "Perceiver", "grasp_frame", "box_grasp_poses", "scene_model_perception",
           "onboard_perception", "aligned_base_pose", "AlignAndPerceive"]


@dataclass
class PerceivedObject:
    """One onboard perception of an object.

    Attributes:
        object_id: Id of the object (as in the scene model).
        cls: Its class.
        pose_in_base: ``(x, y, theta)`` of the object in ``base_link``.
        grasp_poses: By arm, ``(4, 4)`` grasp-frame pose in ``base_link``; z = the approach
            direction (the last Cartesian step moves only along it), y = finger opening (vertical).
        stamp: When it was perceived.
    """

    object_id: str
    cls: ObjectClass
    pose_in_base: NDArray[np.float64]
    grasp_poses: dict[str, NDArray[np.float64]]
    stamp: float = 0.0


class Perceiver(Protocol):
    """Where a :class:`PerceivedObject` comes from: ``(robot, target, config, not_before=None)``
    gives the perception of ``target``, or the reason (str) it saw nothing; ``not_before`` is the
    earliest acceptable sensor stamp."""

    def __call__(self, robot: RobotInterface, target: SceneObject, config: Config,
                 not_before: float | None = None) -> PerceivedObject | str: ...


def grasp_frame(position: ArrayLike, approach_yaw: float) -> NDArray[np.float64]:
    """A ``(4, 4)`` grasp frame at ``position`` approaching horizontally along ``approach_yaw``.

    The convention of :mod:`anticipate.perception.grasp`: z = approach direction, y = finger
    opening direction (vertical), x = y cross z.
    """
    z = np.array([math.cos(approach_yaw), math.sin(approach_yaw), 0.0])
    y = np.array([0.0, 0.0, 1.0])
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = np.cross(y, z), y, z
    T[:3, 3] = np.asarray(position, dtype=float)[:3]
    return T


def box_grasp_poses(pose_in_base: Sequence[float] | NDArray[np.float64], size: Sequence[float],
                    cls: ObjectClass | str,
                    arms: Sequence[str] = ("left", "right"), table_spacing: float = 0.5,
                    chair_spacing: float = 0.3) -> dict[str, NDArray[np.float64]]:
    """Grasp poses on the object edge facing the robot, symmetric about the edge's centre.

    Tables: the end (short edge, along the table's x-axis) facing the robot, at tabletop height,
    ``table_spacing`` apart. Chairs: the backrest (the chair's -x side), at 85 % of the chair's
    height, ``chair_spacing`` apart. The left arm takes the point on the robot's left.
    """
    x, y, th = (float(v) for v in pose_in_base)
    length, width, height = (float(v) for v in size)
    n = np.array([math.cos(th), math.sin(th)])
    cls = ObjectClass(cls)
    if cls is ObjectClass.TABLE:
        toward_robot = n if float(n @ -np.array([x, y])) >= 0 else -n
        edge = np.array([x, y]) + toward_robot * length / 2.0
        z, half = height, table_spacing / 2.0
    else:
        toward_robot = -n
        edge = np.array([x, y]) + toward_robot * length / 2.0
        z, half = 0.85 * height, chair_spacing / 2.0
    approach = -toward_robot
    yaw = math.atan2(approach[1], approach[0])
    along = np.array([-approach[1], approach[0]])  # the robot's left when facing the edge
    poses = {}
    for arm in arms:
        sign = 1.0 if arm == "left" else -1.0
        if len(arms) == 1:
            sign = 0.0
        p = edge + sign * half * along
        poses[arm] = grasp_frame((p[0], p[1], z), yaw)
    return poses


def scene_model_perception(robot: RobotInterface, target: SceneObject, config: Config,
                           not_before: float | None = None) -> PerceivedObject | str:
    """The object as the sensor network's scene model has it, with :func:`box_grasp_poses`.

    ``not_before`` is accepted for the :data:`Perceiver` signature; the scene model is always
    current."""
    obj = robot.scene_model().object(target.object_id)
    if obj is None:
        return f"{target.object_id} is not in the scene model"
    pose = np.asarray(obj.pose, dtype=float)
    if not np.all(np.isfinite(pose)):
        return f"{target.object_id} has no finite pose"
    in_base = se2_compose(se2_inverse(robot.state().pose), pose)
    return PerceivedObject(obj.object_id, obj.cls, in_base,
                           box_grasp_poses(in_base, obj.size, obj.cls, tuple(robot.arms)),
                           robot.now())


def onboard_perception(robot: RobotInterface, target: SceneObject, config: Config,
                       not_before: float | None = None) -> PerceivedObject | str:
    """The paper's onboard perception: the head camera's RGB-D frame through
    :mod:`anticipate.perception.grasp` (object pose in ``base_link`` and two grasp poses).

    Args:
        robot: The robot interface.
        target: The object to perceive (id, class, size).
        config: Config.
        not_before: Frames stamped before this time are refused: the object pose is returned in
            ``base_link`` *now*, so a frame taken before the base or head last moved (a camera
            driver delivers frames with latency, or only when the robot stands still) would put
            the object where it was relative to an older standpoint.
    """
    frame = robot.rgbd()
    if frame is None:
        return "no head camera frame"
    if not_before is not None and frame.stamp < not_before - 1e-6:
        return f"waiting for a head camera frame taken after t = {not_before:.2f} s " \
               f"(newest at {frame.stamp:.2f} s)"
    result = perceive_grasp(frame, config.perception, cls=target.cls.value,
                            sizes={target.object_id: (target.size[0], target.size[1], target.size[2])})
    if result is None:
        return f"no {target.cls.value} in the head camera image"
    if result.object_hint and result.object_hint != target.object_id:
        return f"the nearest {target.cls.value} in view is {result.object_hint}, not {target.object_id}"
    return PerceivedObject(target.object_id, target.cls, np.asarray(result.object_pose, float),
                           {arm: np.asarray(T, float) for arm, T in result.grasps.items()},
                           robot.now())


def aligned_base_pose(perceived: PerceivedObject, size: Sequence[float], config: Config) -> NDArray[np.float64]:
    """The ``base_link`` pose the base should move to so it faces the object squarely.

    Tables: ``grasp.align_distance`` before the end facing the robot, on the table's axis.
    Chairs: ``chair.standoff`` behind the chair's centre, facing it (as ``chair_approach_pose``).
    """
    x, y, th = (float(v) for v in perceived.pose_in_base)
    n = np.array([math.cos(th), math.sin(th)])
    if perceived.cls is ObjectClass.TABLE:
        toward_robot = n if float(n @ -np.array([x, y])) >= 0 else -n
        dist = float(size[0]) / 2.0 + config.grasp.align_distance
    else:
        toward_robot = -n
        dist = config.chair.standoff
    p = np.array([x, y]) + toward_robot * dist
    return np.array([p[0], p[1], wrap_angle(math.atan2(-toward_robot[1], -toward_robot[0]))])


@ports()
class AlignAndPerceive(RobotBehaviour):
    """Perceive the task's object, re-align the base to it, perceive again (paper Sec. III-E).

    Phases: perceive -> drive the base (a proportional controller, at most :attr:`MAX_SPEED`
    and :attr:`MAX_TURN`) until within ``grasp.align_tolerance`` / ``grasp.align_yaw_tolerance``
    of :func:`aligned_base_pose` (fixed in ``map`` from the first perception) -> perceive again,
    from a frame taken after the base stopped -> write ``/task/perceived``.

    Blackboard: reads ``/task/object_id``; writes ``/task/perceived``.

    Robot: ``scene_model().object``, ``state().pose``, ``set_base_velocity``, ``stop_base``, and
    what the perceiver uses (:func:`onboard_perception`: ``rgbd``).

    Status:
        * RUNNING: while perceiving or aligning.
        * SUCCESS: the second perception is on the blackboard.
        * FAILURE: ``object_not_perceived`` (nothing seen for ``tree.perception_timeout``, also
          when ``/task/object_id`` is not in the scene model), ``align_failed`` (not aligned
          within ``tree.align_max_time``).

    Args:
        name: Node name.
        config: Config.
        perceive: The perceiver (default :func:`onboard_perception`).
    """

    MAX_SPEED = 0.2
    """Alignment speed limit, m/s."""
    MAX_TURN = 0.4
    """Alignment turn rate limit, rad/s."""
    GAIN = 1.5
    """Proportional gain of the alignment, 1/s."""

    def __init__(self, name: str = "Align and perceive", config: Config | None = None,
                 perceive: Perceiver | None = None) -> None:
        super().__init__(name, config)
        self.perceive = perceive or onboard_perception
        self._bb = self.bb((Keys.OBJECT_ID, Access.READ), (Keys.PERCEIVED, Access.WRITE))
        self._phase = "perceive"
        self._start = 0.0
        self._phase_start = 0.0
        self._target_pose_map: NDArray[np.float64] | None = None

    def initialise(self) -> None:
        super().initialise()
        self._phase = "perceive"
        self._start = self._phase_start = self.now()
        self._target_pose_map = None

    def _perceive(self) -> PerceivedObject | str:
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        target = self.robot.scene_model().object(object_id) if object_id else None
        if target is None:
            return f"object {object_id!r} is not in the scene model"
        # The second perception, which places the grasp, must see the object from where the
        # base stopped after aligning; the first only sets the alignment target.
        not_before = self._phase_start if self._phase == "perceive_again" else None
        return self.perceive(self.robot, target, self.config, not_before=not_before)

    def update(self) -> Status:
        now = self.now()
        if self._phase in ("perceive", "perceive_again"):
            result = self._perceive()
            if isinstance(result, str):
                if now - self._phase_start > self.config.tree.perception_timeout:
                    self.robot.stop_base()
                    return self.fail("object_not_perceived", result)
                self.feedback_message = f"looking for the object: {result}"
                return Status.RUNNING
            if self._phase == "perceive_again":
                self._bb.set(Keys.PERCEIVED, result)
                x, y, th = result.pose_in_base
                self.feedback_message = f"{result.object_id} at ({x:.2f}, {y:.2f}) m in base_link"
                return Status.SUCCESS
            seen = self.robot.scene_model().object(result.object_id)
            assert seen is not None  # the perceiver was given it from the scene model
            self._target_pose_map = se2_compose(self.robot.state().pose,
                                                aligned_base_pose(result, seen.size, self.config))
            self._phase = "align"
            self._phase_start = now
        # align: drive toward the aligned pose (fixed in map from the first perception)
        target = self._target_pose_map
        assert target is not None  # set with the "align" phase
        pose = self.robot.state().pose
        err = se2_compose(se2_inverse(pose), target)
        dist = float(np.hypot(err[0], err[1]))
        dyaw = float(angle_diff(target[2], pose[2]))
        g = self.config.grasp
        if dist < g.align_tolerance and abs(dyaw) < g.align_yaw_tolerance:
            self.robot.stop_base()
            self._phase = "perceive_again"
            self._phase_start = now
            self.feedback_message = "aligned; perceiving again"
            return Status.RUNNING
        if now - self._phase_start > self.config.tree.align_max_time:
            self.robot.stop_base()
            return self.fail("align_failed", f"still {dist:.2f} m, {math.degrees(dyaw):.1f} deg off")
        v = self.GAIN * err[:2]
        speed = float(np.hypot(*v))
        if speed > self.MAX_SPEED:
            v *= self.MAX_SPEED / speed
        w = float(np.clip(self.GAIN * dyaw, -self.MAX_TURN, self.MAX_TURN))
        self.robot.set_base_velocity(float(v[0]), float(v[1]), w)
        self.feedback_message = f"aligning: {dist:.2f} m, {math.degrees(dyaw):.1f} deg"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.has_robot and self._phase == "align":
            self.robot.stop_base()
