"""Chair leaves: the robot alone picks a chair and pushes or pulls it to its slot by the backrest.

Letting go and checking the chair where it rests: :mod:`anticipate.behaviors.chair_release`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.layout import placed_object_ids, placement_errors
from anticipate.behaviors.ports import ports
from anticipate.config import Config
from anticipate.control.chair import chair_approach_pose, chair_push_velocity, chair_robot_goal
from anticipate.control.placement import object_in_base, robot_goal_for_slot
from anticipate.geometry import angle_diff, circular_mean
from anticipate.scene import ObjectClass

__all__ = ["SelectChair", "PushChairToSlot", "mean_pose"]


def mean_pose(poses: Sequence[ArrayLike] | NDArray[np.float64]) -> tuple[NDArray[np.float64], float, float]:
    """Mean of SE(2) poses (circular mean of the yaw), the largest distance of one from it (m)
    and the largest yaw difference from it (rad)."""
    arr = np.asarray(poses, dtype=float).reshape(-1, 3)
    yaw = float(circular_mean(arr[:, 2]))
    mean = np.array([arr[:, 0].mean(), arr[:, 1].mean(), yaw])
    spread = float(np.max(np.hypot(arr[:, 0] - mean[0], arr[:, 1] - mean[1])))
    yaw_spread = float(np.max(np.abs([angle_diff(th, yaw) for th in arr[:, 2]])))
    return mean, spread, yaw_spread


@ports()
class SelectChair(RobotBehaviour):
    """Picks the chair to move and its slot.

    The chair: the one in the chair pickup area (anywhere without an area) nearest to the robot,
    with a finite pose and not one the mission placed. The slot: the chair slot nearest to that
    chair. The approach pose behind its backrest (``chair.standoff``) is the pickup goal.

    Blackboard: reads ``/mission/layout``, ``/mission/chair_pickup_area``,
    ``/mission/placements``; writes ``/task/object_id``, ``/task/slot``, ``/task/pickup_goal`` and
    ``/task/perceived`` (None).

    Robot: ``scene_model().objects_of_class``, ``state().pose``.

    Status:
        * SUCCESS: a chair and a slot were chosen.
        * FAILURE: ``no_chair_slot``, ``no_chair_in_pickup_area``.
    """

    def __init__(self, name: str = "Select chair", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.LAYOUT, Access.READ), (Keys.CHAIR_AREA, Access.READ),
                           (Keys.OBJECT_ID, Access.WRITE), (Keys.SLOT, Access.WRITE),
                           (Keys.PICKUP_GOAL, Access.WRITE), (Keys.PERCEIVED, Access.WRITE),
                           (Keys.PLACEMENTS, Access.READ))

    def update(self) -> Status:
        layout = self.get(self._bb, Keys.LAYOUT)
        slots = layout.of_class(ObjectClass.CHAIR) if layout is not None else []
        if not slots:
            return self.fail("no_chair_slot", "no chair slot left in the layout")
        area = self.get(self._bb, Keys.CHAIR_AREA)
        placed = placed_object_ids(self.get(self._bb, Keys.PLACEMENTS))
        chairs = [c for c in self.robot.scene_model().objects_of_class(ObjectClass.CHAIR)
                  if np.all(np.isfinite(c.pose)) and (area is None or area.contains(c.pose[:2]))
                  and c.object_id not in placed]
        if not chairs:
            where = area.name if area is not None else "the room"
            return self.fail("no_chair_in_pickup_area", f"no chair in {where}")
        pose = self.robot.state().pose
        chair = min(chairs, key=lambda c: float(np.hypot(*(c.pose[:2] - pose[:2]))))
        slot = min(slots, key=lambda s: float(np.hypot(s.x - chair.pose[0], s.y - chair.pose[1])))
        self._bb.set(Keys.OBJECT_ID, chair.object_id)
        self._bb.set(Keys.SLOT, slot)
        self._bb.set(Keys.PICKUP_GOAL, chair_approach_pose(chair.pose, self.config.chair.standoff))
        self._bb.set(Keys.PERCEIVED, None)
        self.feedback_message = f"{chair.object_id} -> slot {slot.slot_id}"
        self.emit(f"chair task: {chair.object_id} -> slot {slot.slot_id}")
        return Status.SUCCESS


@ports()
class PushChairToSlot(RobotBehaviour):
    """Drives the base with the chair in its grippers until the chair is on ``/task/slot``.

    The robot goal puts the chair, held at its perceived offset in ``base_link``, on the slot
    (:func:`~anticipate.control.placement.robot_goal_for_slot`;
    :func:`~anticipate.control.chair.chair_robot_goal` without a perception); each tick
    :func:`~anticipate.control.chair.chair_push_velocity` drives toward it. The chair slides a
    little in the grasp while the base turns and pushes it, so at the goal the base stops and:

    1. a robot pose estimate that settles off the goal (it lags behind a base that turned the
       chair round) is driven out again (beyond ``chair.reapproach_distance`` /
       ``reapproach_yaw``, at most ``chair.max_reapproaches`` times);
    2. the chair is re-perceived: the scene model's estimates stamped ``chair.perception_settle``
       after the stop, until two successive ones agree within ``chair.perception_agreement`` /
       ``perception_yaw_agreement``. When none agreed by ``chair.perception_timeout``, the mean
       of those that came (at least two, within ``chair.perception_fallback_spread`` of it) is
       acted on, with its spread added to the tolerance;
    3. a chair outside ``chair.place_tolerance`` / ``place_yaw_tolerance`` of its slot (but
       within ``chair.max_correction``: farther is an implausible estimate) has its offset
       re-measured from that estimate, and the base drives the corrected goal (at most
       ``chair.max_corrections`` times).

    Blackboard: reads ``/task/slot``, ``/task/perceived``, ``/task/object_id``; writes
    ``/task/place_goal``.

    Robot: ``state().pose``, ``scene_model().object``, ``grasp_detected``,
    ``set_base_velocity``, ``stop_base``.

    Status:
        * RUNNING: while pushing, re-perceiving or correcting; holding still while a gripper
          lost the backrest for less than ``carry.release_timeout``.
        * SUCCESS: the chair is on its slot (or no estimate can tell otherwise, or the
          corrections are used up).
        * FAILURE: ``no_slot`` (no slot), ``chair_slipped`` (a gripper lost the backrest for
          ``carry.release_timeout``), ``chair_blocked`` (the distance did not shrink by 5 cm
          within ``nav.progress_timeout``), ``invalid_pose`` (robot pose or goal not finite).

    Attributes:
        corrections: Corrected goals driven in this run.
        reapproaches: Re-approaches of a goal the robot settled off.
    """

    def __init__(self, name: str = "Push chair to slot", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.SLOT, Access.READ), (Keys.PERCEIVED, Access.READ),
                           (Keys.OBJECT_ID, Access.READ), (Keys.PLACE_GOAL, Access.WRITE))
        self._goal: NDArray[np.float64] | None = None
        self._lost_since: float | None = None
        self._best = (np.inf, 0.0)
        self._stopped_at: float | None = None
        self._last_estimate: tuple[float, NDArray[np.float64]] | None = None
        self._estimates: list[NDArray[np.float64]] = []
        self.corrections = 0
        self.reapproaches = 0

    def initialise(self) -> None:
        super().initialise()
        slot = self.get(self._bb, Keys.SLOT)
        perceived = self.get(self._bb, Keys.PERCEIVED)
        if slot is None:
            self._goal = None
        elif perceived is not None:
            self._goal = robot_goal_for_slot(slot, perceived.pose_in_base)
        else:
            self._goal = chair_robot_goal(slot, self.config.chair.standoff)
        if self._goal is not None:
            self._bb.set(Keys.PLACE_GOAL, np.asarray(self._goal, float).copy())
        self._lost_since = None
        self._best = (np.inf, self.now())
        self._stopped_at = None
        self._last_estimate = None
        self._estimates = []
        self.corrections = 0
        self.reapproaches = 0

    def _unsettled_estimate(self) -> tuple[NDArray[np.float64], float, float] | None:
        """``(mean pose, spread, yaw spread)`` of the estimates stamped after the stop when none
        agreed with the one before it, or None (fewer than two: a single estimate of a chair
        beside the robot is not trusted; or scattered beyond
        ``chair.perception_fallback_spread`` / ``_yaw_spread``)."""
        cfg = self.config.chair
        if len(self._estimates) < 2:
            return None
        mean, spread, yaw_spread = mean_pose(self._estimates)
        if spread > cfg.perception_fallback_spread or yaw_spread > cfg.perception_fallback_yaw_spread:
            return None
        return mean, spread, yaw_spread

    def _check_placement(self, now: float, goal: NDArray[np.float64], stopped_at: float) -> Status:
        """At ``goal``, base stopped since ``stopped_at``: re-perceive the chair; done, or a
        corrected goal."""
        cfg = self.config.chair
        slot = self.get(self._bb, Keys.SLOT)
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        waited = now - stopped_at
        # The pose estimate lags behind a base that turned a chair round: once it settled, a
        # robot pose off the goal is driven out again before the chair is judged.
        pose = self.robot.state().pose
        off = chair_push_velocity(pose, goal, cfg)
        if (not off.reached and waited >= cfg.perception_settle
                and (off.pos_error > cfg.reapproach_distance
                     or abs(off.yaw_error) > cfg.reapproach_yaw)
                and self.reapproaches < cfg.max_reapproaches):
            self.reapproaches += 1
            self._stopped_at = None
            self._best = (np.inf, now)
            self.emit(f"robot {off.pos_error:.3f} m off its chair goal after stopping: "
                      f"approaching again ({self.reapproaches})")
            return Status.RUNNING
        obj = self.robot.scene_model().object(object_id) if object_id else None
        fresh = (obj is not None and np.all(np.isfinite(obj.pose))
                 and obj.stamp >= stopped_at + cfg.perception_settle
                 and waited >= cfg.perception_settle)
        settled = False
        if fresh and obj is not None:
            last = self._last_estimate
            if last is None or obj.stamp > last[0]:
                settled = last is not None and (
                    float(np.hypot(*(obj.pose[:2] - last[1][:2]))) <= cfg.perception_agreement
                    and abs(angle_diff(obj.pose[2], last[1][2])) <= cfg.perception_yaw_agreement)
                self._last_estimate = (float(obj.stamp), np.asarray(obj.pose, float).copy())
                self._estimates.append(self._last_estimate[1])
        if not settled and waited < cfg.perception_timeout:
            self.feedback_message = f"at the goal: re-perceiving {object_id} ({waited:.1f} s)"
            return Status.RUNNING
        if slot is None:
            self.feedback_message = "chair on its slot (no slot to check it against)"
            return Status.SUCCESS
        estimate = np.asarray(obj.pose, float) if settled and obj is not None else None
        slack = (0.0, 0.0)
        if estimate is None:
            # No estimate agreed with the one before it (views beside the robot disagree): their
            # mean still shows a chair that ended farther off than they disagree, and acting on
            # it leaves at most that disagreement.
            fallback = self._unsettled_estimate()
            if fallback is not None:
                estimate, spread, yaw_spread = fallback
                slack = (spread, float(np.degrees(yaw_spread)))
        if estimate is None:
            self.feedback_message = "chair on its slot (no settled re-perception)"
            return Status.SUCCESS
        trans, yaw = placement_errors(estimate, slot, ObjectClass.CHAIR)
        if (trans <= cfg.place_tolerance + slack[0]
                and yaw <= np.degrees(cfg.place_yaw_tolerance) + slack[1]) \
                or self.corrections >= cfg.max_corrections:
            self.feedback_message = f"chair on its slot ({trans:.3f} m, {yaw:.1f} deg)"
            return Status.SUCCESS
        if trans > cfg.max_correction or yaw > np.degrees(cfg.max_correction_yaw):
            self.emit(f"chair seen {trans:.2f} m, {yaw:.0f} deg off its slot: not a slide in the "
                      f"grasp, placed without a correction")
            self.feedback_message = "chair on its slot (the re-perception is implausible)"
            return Status.SUCCESS
        # The chair slid in the grasp: where it really sits in base_link now gives the goal.
        offset = object_in_base(self.robot.state().pose, estimate)
        self._goal = robot_goal_for_slot(slot, offset)
        self._bb.set(Keys.PLACE_GOAL, np.asarray(self._goal, float).copy())
        self.corrections += 1
        how = "" if settled else f" (mean of {len(self._estimates)} unsettled estimates)"
        self._stopped_at = None
        self._estimates = []
        self._best = (np.inf, now)
        self.emit(f"chair {trans:.3f} m, {yaw:.1f} deg off its slot{how}: correction {self.corrections}")
        self.feedback_message = f"correcting: {trans:.3f} m, {yaw:.1f} deg off the slot"
        return Status.RUNNING

    def update(self) -> Status:
        goal = self._goal
        if goal is None:
            return self.fail("no_slot", "no chair slot on the blackboard")
        now = self.now()
        if not all(self.robot.grasp_detected(arm) for arm in self.robot.arms):
            self.robot.stop_base()
            if self._lost_since is None:
                self._lost_since = now
            if now - self._lost_since >= self.config.carry.release_timeout:
                return self.fail("chair_slipped", "the backrest slipped out of the grippers")
            self.feedback_message = "grasp lost: holding still"
            return Status.RUNNING
        self._lost_since = None
        if self._stopped_at is not None:
            self.robot.stop_base()
            return self._check_placement(now, goal, self._stopped_at)
        cmd = chair_push_velocity(self.robot.state().pose, goal, self.config.chair)
        if cmd.reached:
            self.robot.stop_base()
            self._stopped_at = now
            self._last_estimate = None
            self._estimates = []
            self.feedback_message = "at the goal: re-perceiving the chair"
            return Status.RUNNING
        if cmd.phase == "invalid":
            self.robot.stop_base()
            return self.fail("invalid_pose", "the robot pose or the chair goal is not finite")
        if cmd.pos_error < self._best[0] - 0.05:
            self._best = (cmd.pos_error, now)
        elif now - self._best[1] > self.config.nav.progress_timeout and cmd.pos_error > 0.05:
            self.robot.stop_base()
            return self.fail("chair_blocked", f"no progress for {now - self._best[1]:.0f} s, "
                                              f"{cmd.pos_error:.2f} m from the slot")
        self.robot.set_base_velocity(*(float(v) for v in cmd.velocity))
        self.feedback_message = f"{cmd.pos_error:.2f} m, {np.degrees(cmd.yaw_error):.1f} deg to the slot"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.has_robot and new_status is Status.INVALID:
            self.robot.stop_base()
