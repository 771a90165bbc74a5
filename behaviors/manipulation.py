"""Manipulation leaves: arm motions, grippers, grasp check, compliance, placing.

Arm joint configurations are predefined (paper Sec. III-E: "predefined joint space commands"):
:data:`HOME_JOINTS` and :data:`PREGRASP_JOINTS` for the right arm of the TIAGo++-class robot of
``sim/models/tiago.urdf`` (``arm_right_1`` .. ``arm_right_7``: yaw, pitch, roll, pitch, roll,
pitch, roll); the left arm mirrors them (:func:`mirror_for_left`: the yaw and roll joints change
sign). The pre-grasp configurations were solved once by IK on that model for a grasp frame that
approaches along ``base_link`` x (z = approach, y = up): tables (0.38, -0.25, 0.85) m, chairs
(0.40, -0.20, 0.90) m; from there the perceived grasps 0.45-0.65 m ahead are reachable. Arms with
another number of joints get a named failure (``no_pregrasp_configuration``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from py_trees.common import Access, Status

from anticipate.config import Config
from anticipate.robot.interface import ActionHandle, ActionState
from anticipate.scene import ObjectClass

from anticipate.behaviors.common import Keys, RobotBehaviour

__all__ = ["HOME_JOINTS", "PREGRASP_JOINTS", "mirror_for_left", "arm_targets", "ActionLeaf",
           "MoveArmsToPregrasp", "MoveArmsHome", "ReachGrasp", "SetGrippers", "GraspDetected",
           "EnableCompliance", "DisableCompliance", "RetractFromGrasp", "offset_along_approach",
           "ArmsStowed"]

HOME_JOINTS: tuple[float, ...] = (-0.1, 1.3, 0.0, -2.2, 0.0, 0.9, 0.0)
"""Right arm folded beside the torso, gripper at about (0.41, -0.19, 0.79) m in ``base_link``."""

PREGRASP_JOINTS: dict[str, tuple[float, ...]] = {
    "table": (-0.036, 1.106, 0.382, -2.273, 0.399, 1.231, 1.251),
    "chair": (0.116, 0.906, 0.325, -2.241, 0.148, 1.339, 1.337),
}
"""Right arm forward, gripper level and pointing ahead, by class (rad)."""

_MIRRORED = (True, False, True, False, True, False, True)


def mirror_for_left(q: Sequence[float]) -> tuple[float, ...]:
    """The left arm's configuration that mirrors the right arm's ``q`` about the sagittal plane."""
    return tuple(-v if flip else v for v, flip in zip(q, _MIRRORED))


def arm_targets(arms: Sequence[str], q_right: Sequence[float]) -> dict[str, list[float]]:
    """``{arm: 7 joints}`` for ``arms`` from the right arm's configuration."""
    return {arm: list(mirror_for_left(q_right) if arm == "left" else q_right) for arm in arms}


def _joint_targets(robot, q_right: Sequence[float]) -> dict[str, list[float]] | str:
    """Targets for every arm of ``robot``, or the reason there are none (another arm model)."""
    for arm in robot.arms:
        n = len(robot.arm_joint_names(arm))
        if n != len(q_right):
            return (f"the {arm} arm has {n} joints; predefined configurations exist for "
                    f"{len(q_right)}-joint arms only")
    return arm_targets(robot.arms, q_right)


def offset_along_approach(T: np.ndarray, distance: float) -> np.ndarray:
    """``T`` moved ``distance`` backwards along its approach axis (the grasp frame's z-axis, the
    convention of :mod:`anticipate.perception.grasp`)."""
    out = np.asarray(T, dtype=float).copy()
    out[:3, 3] -= distance * out[:3, 2]
    return out


class ActionLeaf(RobotBehaviour):
    """A leaf around one long robot action: ``start`` in initialise, poll, cancel in terminate.

    Subclasses implement :meth:`start` (returning the handle, or a str reason to fail with
    ``failure``). The action's own failure name is passed on (``ik_unreachable``...).
    """

    failure = "action_failed"

    def __init__(self, name: str, config: Config | None = None):
        super().__init__(name, config)
        self.handle: ActionHandle | None = None
        self._reason: str | None = None

    def start(self) -> ActionHandle | str:  # pragma: no cover - abstract
        raise NotImplementedError

    def initialise(self) -> None:
        super().initialise()
        self.handle = None
        started = self.start()
        if isinstance(started, str):
            self._reason = started
        else:
            self._reason = None
            self.handle = started

    def update(self) -> Status:
        if self._reason is not None:
            return self.fail(self.failure, self._reason)
        status = self.handle.status()
        if status.state is ActionState.SUCCEEDED:
            self.feedback_message = "done"
            return Status.SUCCESS
        if status.state is ActionState.FAILED:
            return self.fail(status.failure or self.failure, status.message or "failed")
        if status.state is ActionState.CANCELLED:
            return self.fail(self.failure, "the action was cancelled by the robot")
        self.feedback_message = status.message or f"{100 * status.progress:.0f} %"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.handle is not None and not self.handle.done:
            self.handle.cancel()
        self.handle = None


class MoveArmsToPregrasp(ActionLeaf):
    """Both arms from wherever they are to the pre-grasp configuration of ``cls`` (jerk-limited)."""

    failure = "arm_motion_failed"

    def __init__(self, name: str = "Arms to pre-grasp", cls: ObjectClass | str = "table",
                 config: Config | None = None):
        super().__init__(name, config)
        self.cls = ObjectClass(cls)

    def start(self) -> ActionHandle | str:
        targets = _joint_targets(self.robot, PREGRASP_JOINTS[self.cls.value])
        if isinstance(targets, str):
            self.failure = "no_pregrasp_configuration"
            return targets
        return self.robot.move_arm_joints(targets)


class MoveArmsHome(ActionLeaf):
    """Both arms to the home configuration."""

    failure = "arm_motion_failed"

    def start(self) -> ActionHandle | str:
        targets = _joint_targets(self.robot, HOME_JOINTS)
        if isinstance(targets, str):
            self.failure = "no_pregrasp_configuration"
            return targets
        return self.robot.move_arm_joints(targets)


class ArmsStowed(RobotBehaviour):
    """SUCCESS when both arms are within ``tolerance`` rad of home and no gripper holds anything
    (the base may drive), else FAILURE. A task that failed half way (a release that timed out)
    can leave the arms out over furniture; driving off would sweep it along.

    Args:
        tolerance: Largest joint difference from :data:`HOME_JOINTS`, rad.
    """

    def __init__(self, name: str = "Arms stowed?", tolerance: float = 0.1,
                 config: Config | None = None):
        super().__init__(name, config)
        self.tolerance = float(tolerance)

    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        targets = _joint_targets(self.robot, HOME_JOINTS)
        if isinstance(targets, str):
            self.feedback_message = targets
            return Status.FAILURE
        holding = [arm for arm in self.robot.arms if self.robot.grasp_detected(arm)]
        if holding:
            self.feedback_message = f"the {', '.join(holding)} gripper(s) hold something"
            return Status.FAILURE
        joints = self.robot.state().joint_positions
        worst = 0.0
        for arm, q in targets.items():
            for name, value in zip(self.robot.arm_joint_names(arm), q):
                worst = max(worst, abs(float(joints.get(name, np.nan)) - value))
        if not worst <= self.tolerance:  # NaN (a joint not reported) counts as not stowed
            self.feedback_message = f"arms {worst:.2f} rad from home"
            return Status.FAILURE
        self.feedback_message = "arms stowed"
        return Status.SUCCESS


class ReachGrasp(ActionLeaf):
    """Two-step Cartesian path to the perceived grasp poses (paper Sec. III-E).

    Per arm: first to the pre-grasp pose ``grasp.pregrasp_offset`` before the grasp along the
    approach axis, then along that axis only to the grasp pose. Fails with ``no_grasp_poses``
    without a perception, or with the robot's failure (``ik_unreachable``).
    """

    failure = "reach_failed"

    def __init__(self, name: str = "Reach grasp", config: Config | None = None):
        super().__init__(name, config)
        self._bb = self.bb((Keys.PERCEIVED, Access.READ))

    def start(self) -> ActionHandle | str:
        perceived = self.get(self._bb, Keys.PERCEIVED)
        if perceived is None:
            self.failure = "no_grasp_poses"
            return "no perceived grasp poses on the blackboard"
        offset = self.config.grasp.pregrasp_offset
        paths = {arm: [offset_along_approach(T, offset), np.asarray(T, float)]
                 for arm, T in perceived.grasp_poses.items() if arm in self.robot.arms}
        if not paths:
            self.failure = "no_grasp_poses"
            return "the perceived grasp poses are for no arm of this robot"
        return self.robot.move_arm_cartesian(paths, speed=self.config.grasp.cartesian_speed)


class RetractFromGrasp(ActionLeaf):
    """Placing is the grasp in reverse: from the grasp pose back along the approach axis.

    With ``lower`` (tables) the opened hands first move ``grasp.release_lower`` down.
    """

    failure = "retract_failed"

    def __init__(self, name: str = "Retract", config: Config | None = None, lower: bool = False):
        super().__init__(name, config)
        self.lower = lower

    def start(self) -> ActionHandle | str:
        ee = self.robot.state().ee_poses
        offset = self.config.grasp.pregrasp_offset
        paths = {}
        for arm in self.robot.arms:
            if arm not in ee:
                continue
            # Down first (off the lower finger the released edge rests on), then back.
            if self.lower and self.config.grasp.release_lower > 0.0:
                lowered = np.asarray(ee[arm], dtype=float).copy()
                lowered[2, 3] -= self.config.grasp.release_lower
                paths[arm] = [lowered, offset_along_approach(lowered, offset)]
            else:
                paths[arm] = [offset_along_approach(ee[arm], offset)]
        return self.robot.move_arm_cartesian(paths, speed=self.config.grasp.cartesian_speed)


class SetGrippers(ActionLeaf):
    """Opens or closes both grippers."""

    failure = "gripper_failed"

    def __init__(self, name: str, closed: bool, config: Config | None = None):
        super().__init__(name, config)
        self.closed = closed

    def start(self) -> ActionHandle | str:
        return self.robot.set_grippers(list(self.robot.arms), self.closed)


class GraspDetected(RobotBehaviour):
    """SUCCESS when every gripper holds the object, else FAILURE ``grasp_slipped``."""

    def update(self) -> Status:
        empty = [arm for arm in self.robot.arms if not self.robot.grasp_detected(arm)]
        if empty:
            return self.fail("grasp_slipped", f"nothing in the {', '.join(empty)} gripper(s)")
        self.feedback_message = "grasp holds"
        self.emit("grasped")
        return Status.SUCCESS


class EnableCompliance(RobotBehaviour):
    """Arms to gravity compensation holding ``payload_kg`` (the robot's share of the table)."""

    def __init__(self, name: str = "Compliance on", payload_kg: float | None = None,
                 config: Config | None = None):
        super().__init__(name, config)
        self.payload_kg = payload_kg

    def update(self) -> Status:
        payload = 0.5 * self.config.carry.table_mass if self.payload_kg is None else self.payload_kg
        self.robot.set_compliance(True, payload)
        self.feedback_message = f"compliant, holding {payload:.1f} kg"
        return Status.SUCCESS


class DisableCompliance(RobotBehaviour):
    """Arms back to position control, holding the current configuration."""

    def update(self) -> Status:
        self.robot.set_compliance(False)
        self.feedback_message = "stiff"
        return Status.SUCCESS
