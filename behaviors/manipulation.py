"""Manipulation leaves: arm motions, grippers, grasp check, compliance, placing.

Arm joint configurations are predefined (paper Sec. III-E: "predefined joint space commands"):
the home and pre-grasp configurations of :mod:`anticipate.robot.model`, given for the right arm
and mirrored for the left. Arms with another number of joints get a named failure
(``no_pregrasp_configuration``).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.ports import Port, ports
from anticipate.config import Config
from anticipate.furniture import FURNITURE_MASS
from anticipate.robot.interface import ActionHandle, ActionState, RobotInterface
from anticipate.robot.model import HOME_JOINTS, PREGRASP_JOINTS, arm_targets
from anticipate.scene import ObjectClass

__all__ = ["ActionLeaf", "MoveArmsToPregrasp", "MoveArmsHome", "ReachGrasp", "SetGrippers",
           "GraspDetected", "EnableCompliance", "DisableCompliance", "RetractFromGrasp",
           "offset_along_approach", "ArmsStowed"]


def _joint_targets(robot: RobotInterface, q_right: Sequence[float]) -> dict[str, list[float]] | str:
    """Targets for every arm of ``robot``, or the reason there are none (another arm model)."""
    for arm in robot.arms:
        n = len(robot.arm_joint_names(arm))
        if n != len(q_right):
            return (f"the {arm} arm has {n} joints; predefined configurations exist for "
                    f"{len(q_right)}-joint arms only")
    return arm_targets(robot.arms, q_right)


def offset_along_approach(T: NDArray[np.float64], distance: float) -> NDArray[np.float64]:
    """``T`` moved ``distance`` backwards along its approach axis (the grasp frame's z-axis, the
    convention of :mod:`anticipate.perception.grasp`)."""
    out = np.asarray(T, dtype=float).copy()
    out[:3, 3] -= distance * out[:3, 2]
    return out


class ActionLeaf(RobotBehaviour):
    """A leaf around one long robot action: started in ``initialise``, polled, cancelled in
    ``terminate``.

    Subclasses implement :meth:`start`, returning the action's handle, or a str reason to fail
    with :attr:`failure` without starting anything.

    Status:
        * RUNNING: while the action runs.
        * SUCCESS: the action succeeded.
        * FAILURE: :attr:`failure` when :meth:`start` gave a reason or the robot cancelled the
          action; the action's own failure name when it failed (``ik_unreachable``...).
    """

    failure = "action_failed"

    def __init__(self, name: str, config: Config | None = None) -> None:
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
        handle = self.handle
        assert handle is not None  # initialise started one (no reason)
        status = handle.status()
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


@ports(Port("cls", ObjectClass))
class MoveArmsToPregrasp(ActionLeaf):
    """Every arm from wherever it is to the pre-grasp configuration of ``cls`` (jerk-limited).

    Robot: ``arm_joint_names``, ``move_arm_joints`` with :data:`anticipate.robot.model.PREGRASP_JOINTS`.

    Status: as :class:`ActionLeaf`; FAILURE ``no_pregrasp_configuration`` for an arm whose number
    of joints has no predefined configuration, ``arm_motion_failed`` when the robot cancels.

    Args:
        name: Node name.
        cls: The object class whose pre-grasp configuration to take.
        config: Config.
    """

    failure = "arm_motion_failed"

    def __init__(self, name: str = "Arms to pre-grasp", cls: ObjectClass | str = "table",
                 config: Config | None = None) -> None:
        super().__init__(name, config)
        self.cls = ObjectClass(cls)

    def start(self) -> ActionHandle | str:
        targets = _joint_targets(self.robot, PREGRASP_JOINTS[self.cls.value])
        if isinstance(targets, str):
            self.failure = "no_pregrasp_configuration"
            return targets
        return self.robot.move_arm_joints(targets)


@ports()
class MoveArmsHome(ActionLeaf):
    """Every arm to the home configuration (:data:`anticipate.robot.model.HOME_JOINTS`).

    Robot: ``arm_joint_names``, ``move_arm_joints``.

    Status: as :class:`ActionLeaf`; FAILURE ``no_pregrasp_configuration`` for an arm without a
    predefined configuration, ``arm_motion_failed`` when the robot cancels.
    """

    failure = "arm_motion_failed"

    def start(self) -> ActionHandle | str:
        targets = _joint_targets(self.robot, HOME_JOINTS)
        if isinstance(targets, str):
            self.failure = "no_pregrasp_configuration"
            return targets
        return self.robot.move_arm_joints(targets)


@ports(Port("tolerance", float, unit="rad"), condition=True)
class ArmsStowed(RobotBehaviour):
    """Condition: may the base drive? The arms are home and no gripper holds anything.

    A task that failed half way (a release that timed out) can leave the arms out over
    furniture; driving off would sweep it along.

    Robot: ``arm_joint_names``, ``grasp_detected``, ``state().joint_positions``.

    Status:
        * SUCCESS: every arm joint within ``tolerance`` of home and every gripper empty.
        * FAILURE: otherwise (no named failure: the caller stows the arms), also for an arm
          without a predefined configuration or a joint the state does not report.

    Args:
        name: Node name.
        tolerance: Largest joint difference from the home configuration, rad.
        config: Config.
    """

    def __init__(self, name: str = "Arms stowed?", tolerance: float = 0.1,
                 config: Config | None = None) -> None:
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
            for name, value in zip(self.robot.arm_joint_names(arm), q, strict=False):
                worst = max(worst, abs(float(joints.get(name, np.nan)) - value))
        if not worst <= self.tolerance:  # NaN (a joint not reported) counts as not stowed
            self.feedback_message = f"arms {worst:.2f} rad from home"
            return Status.FAILURE
        self.feedback_message = "arms stowed"
        return Status.SUCCESS


@ports()
class ReachGrasp(ActionLeaf):
    """Two-step Cartesian path to the perceived grasp poses (paper Sec. III-E).

    Per arm: first to the pre-grasp pose ``grasp.pregrasp_offset`` before the grasp along the
    approach axis, then along that axis only to the grasp pose.

    Blackboard: reads ``/task/perceived``.

    Robot: ``move_arm_cartesian`` at ``grasp.cartesian_speed``.

    Status: as :class:`ActionLeaf`; FAILURE ``no_grasp_poses`` without a perception or without a
    grasp pose for an arm of this robot, the robot's failure (``ik_unreachable``) when the path
    has no IK solution, ``reach_failed`` when the robot cancels.
    """

    failure = "reach_failed"

    def __init__(self, name: str = "Reach grasp", config: Config | None = None) -> None:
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


@ports(Port("lower", bool))
class RetractFromGrasp(ActionLeaf):
    """Placing is the grasp in reverse: from the grasp pose back along the approach axis.

    With ``lower`` (tables) the opened hands first move ``grasp.release_lower`` down.

    Robot: ``state().ee_poses``, ``move_arm_cartesian`` at ``grasp.cartesian_speed``.

    Status: as :class:`ActionLeaf`; FAILURE with the robot's failure (``ik_unreachable``), or
    ``retract_failed`` when the robot cancels.

    Args:
        name: Node name.
        config: Config.
        lower: Move the opened hands down before retracting.
    """

    failure = "retract_failed"

    def __init__(self, name: str = "Retract", config: Config | None = None,
                 lower: bool = False) -> None:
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


@ports(Port("closed", bool))
class SetGrippers(ActionLeaf):
    """Opens or closes every gripper.

    An open is for letting go: one whose action fails (``gripper_timeout``: fingers that do not
    come to rest, jittering on the edge of the object they let go) while no gripper holds
    anything has done its job. It succeeds, and the trouble is a warning of the task
    (``/task/warnings``, recorded with the placement) and a progress line, not a failure.

    Blackboard: appends to ``/task/warnings`` (an open that failed with nothing held).

    Robot: ``set_grippers``, ``grasp_detected`` (an open that failed).

    Status: as :class:`ActionLeaf`; FAILURE with the robot's failure or ``gripper_failed``
    (an open: only while a gripper still holds something).

    Args:
        name: Node name.
        closed: Close (True) or open (False).
        config: Config.
    """

    failure = "gripper_failed"

    def __init__(self, name: str, closed: bool, config: Config | None = None) -> None:
        super().__init__(name, config)
        self.closed = closed
        self._task = self.bb((Keys.WARNINGS, Access.WRITE))

    def start(self) -> ActionHandle | str:
        return self.robot.set_grippers(list(self.robot.arms), self.closed)

    def update(self) -> Status:
        handle = self.handle
        status = handle.status() if handle is not None and self._reason is None else None
        if (status is None or self.closed or status.state is not ActionState.FAILED
                or any(self.robot.grasp_detected(arm) for arm in self.robot.arms)):
            return super().update()
        warning = f"{self.name}: {status.failure or self.failure} with nothing held ({status.message or 'failed'})"
        warnings = list(self.get(self._task, Keys.WARNINGS) or [])
        warnings.append(warning)
        self._task.set(Keys.WARNINGS, warnings)
        self.emit(f"warning: {warning}: let go")
        self.feedback_message = f"let go ({status.failure or self.failure})"
        return Status.SUCCESS


@ports(condition=True)
class GraspDetected(RobotBehaviour):
    """Condition: does every gripper hold the object?

    Robot: ``grasp_detected``.

    Status:
        * SUCCESS: every gripper holds something (emits ``grasped``).
        * FAILURE: ``grasp_slipped`` when a gripper is empty.
    """

    def update(self) -> Status:
        empty = [arm for arm in self.robot.arms if not self.robot.grasp_detected(arm)]
        if empty:
            return self.fail("grasp_slipped", f"nothing in the {', '.join(empty)} gripper(s)")
        self.feedback_message = "grasp holds"
        self.emit("grasped")
        return Status.SUCCESS


@ports(Port("payload_kg", float, unit="kg"))
class EnableCompliance(RobotBehaviour):
    """Arms to gravity compensation holding ``payload_kg`` (the robot's share of the table).

    Robot: ``set_compliance(True, payload)``.

    Status:
        * SUCCESS: at once.

    Args:
        name: Node name.
        payload_kg: The payload, kg (None: half the table's mass).
        config: Config.
    """

    def __init__(self, name: str = "Compliance on", payload_kg: float | None = None,
                 config: Config | None = None) -> None:
        super().__init__(name, config)
        self.payload_kg = payload_kg

    def update(self) -> Status:
        payload = 0.5 * FURNITURE_MASS["table"] if self.payload_kg is None else self.payload_kg
        self.robot.set_compliance(True, payload)
        self.feedback_message = f"compliant, holding {payload:.1f} kg"
        return Status.SUCCESS


@ports()
class DisableCompliance(RobotBehaviour):
    """Arms back to position control, holding the current configuration.

    Robot: ``set_compliance(False)``.

    Status:
        * SUCCESS: at once.
    """

    def update(self) -> Status:
        self.robot.set_compliance(False)
        self.feedback_message = "stiff"
        return Status.SUCCESS
