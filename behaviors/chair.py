"""Chair leaves: the robot alone grasps the backrest and pushes or pulls the chair to its slot."""

from __future__ import annotations

import numpy as np
from py_trees.common import Access, Status

from anticipate.config import Config
from anticipate.geometry import angle_diff
from anticipate.scene import ObjectClass

from anticipate.behaviors.common import Keys, RobotBehaviour

__all__ = ["SelectChair", "PushChairToSlot", "BackAway", "VerifyChairOnSlot", "mean_pose"]


def mean_pose(poses) -> tuple[np.ndarray, float, float]:
    """Mean of SE(2) poses (circular mean of the yaw), the largest distance of one from it (m)
    and the largest yaw difference from it (rad)."""
    arr = np.asarray(poses, dtype=float).reshape(-1, 3)
    yaw = float(np.arctan2(np.sin(arr[:, 2]).mean(), np.cos(arr[:, 2]).mean()))
    mean = np.array([arr[:, 0].mean(), arr[:, 1].mean(), yaw])
    spread = float(np.max(np.hypot(arr[:, 0] - mean[0], arr[:, 1] - mean[1])))
    yaw_spread = float(np.max(np.abs([angle_diff(th, yaw) for th in arr[:, 2]])))
    return mean, spread, yaw_spread


class SelectChair(RobotBehaviour):
    """Picks the chair in the chair pickup area nearest to the robot (not one the mission placed)
    and the chair slot nearest to that chair; writes ``/task/object_id``, ``/task/slot`` and the approach pose behind the
    backrest as ``/task/pickup_goal``. Fails with ``no_chair_slot`` or ``no_chair_in_pickup_area``.
    """

    def __init__(self, name: str = "Select chair", config: Config | None = None):
        super().__init__(name, config)
        self._bb = self.bb((Keys.LAYOUT, Access.READ), (Keys.CHAIR_AREA, Access.READ),
                           (Keys.OBJECT_ID, Access.WRITE), (Keys.SLOT, Access.WRITE),
                           (Keys.PICKUP_GOAL, Access.WRITE), (Keys.PERCEIVED, Access.WRITE),
                           (Keys.PLACEMENTS, Access.READ))

    def update(self) -> Status:
        from anticipate.behaviors.layout import placed_object_ids
        from anticipate.control.chair import chair_approach_pose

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


class PushChairToSlot(RobotBehaviour):
    """Drives the base with the chair in its grippers until the chair is on ``/task/slot``.

    The robot goal puts the chair, held at its perceived offset in ``base_link``, on the slot
    (``placement.robot_goal_for_slot``; ``chair.chair_robot_goal`` without a perception). Each tick
    ``chair_push_velocity``. The chair slides a little in the grasp while the base turns and pushes
    it, so at the goal the base stops; a robot pose estimate that settles off the goal (it lags
    behind a base that turned the chair round) is driven out again
    (``chair.reapproach_distance``, at most ``chair.max_reapproaches`` times); then the chair is
    re-perceived (the scene model's estimate
    stamped ``chair.perception_settle`` after the stop, once two successive estimates agree within
    ``chair.perception_agreement``): outside ``chair.place_tolerance`` /
    ``chair.place_yaw_tolerance`` of its slot, the offset is re-measured from that estimate and the
    base drives the corrected goal (at most ``chair.max_corrections`` times). When no two
    estimates agreed by ``chair.perception_timeout`` (views beside the robot disagree by
    centimetres), the mean of those stamped after the stop, if
    they lie within ``chair.perception_fallback_spread`` of it, is acted on once the chair is
    farther off than the tolerance plus that spread (never a single one). Fails with
    ``chair_slipped`` when a gripper lost the backrest for ``carry.release_timeout``,
    ``chair_blocked`` when the distance did not shrink by 5 cm within ``nav.progress_timeout``.
    Writes ``/task/place_goal``.
    """

    def __init__(self, name: str = "Push chair to slot", config: Config | None = None):
        super().__init__(name, config)
        self._bb = self.bb((Keys.SLOT, Access.READ), (Keys.PERCEIVED, Access.READ),
                           (Keys.OBJECT_ID, Access.READ), (Keys.PLACE_GOAL, Access.WRITE))
        self._goal: np.ndarray | None = None
        self._lost_since: float | None = None
        self._best = (np.inf, 0.0)
        self._stopped_at: float | None = None
        self._last_estimate: tuple[float, np.ndarray] | None = None
        self._estimates: list[np.ndarray] = []
        self.corrections = 0
        self.reapproaches = 0

    def initialise(self) -> None:
        super().initialise()
        from anticipate.control.chair import chair_robot_goal
        from anticipate.control.placement import robot_goal_for_slot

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

    def _unsettled_estimate(self) -> tuple[np.ndarray, float, float] | None:
        """``(mean pose, spread, yaw spread)`` of the estimates stamped after the stop when none
        agreed with the one before it, or None (fewer than two: single estimates of a chair at
        rest beside the robot were seen 6-20 cm and up to 30 deg off in the lab; or scattered
        beyond ``chair.perception_fallback_spread``/``_yaw_spread``)."""
        cfg = self.config.chair
        if len(self._estimates) < 2:
            return None
        mean, spread, yaw_spread = mean_pose(self._estimates)
        if spread > cfg.perception_fallback_spread or yaw_spread > cfg.perception_fallback_yaw_spread:
            return None
        return mean, spread, yaw_spread

    def _check_placement(self, now: float) -> Status:
        """At the goal, base stopped: re-perceive the chair; done, or a corrected goal."""
        from anticipate.behaviors.layout import placement_errors
        from anticipate.control.chair import chair_push_velocity
        from anticipate.control.placement import object_in_base, robot_goal_for_slot

        cfg = self.config.chair
        slot = self.get(self._bb, Keys.SLOT)
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        waited = now - self._stopped_at
        # The pose estimate lags behind a base that turned a chair round: once it settled, a
        # robot pose off the goal is driven out again before the chair is judged.
        pose = self.robot.state().pose
        off = chair_push_velocity(pose, self._goal, cfg)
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
                 and obj.stamp >= self._stopped_at + cfg.perception_settle
                 and waited >= cfg.perception_settle)
        settled = False
        if fresh:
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
        estimate = np.asarray(obj.pose, float) if settled else None
        slack = (0.0, 0.0)
        if estimate is None:
            # No estimate agreed with the one before it (views beside the robot disagree by
            # centimetres): their mean still shows a chair that ended farther off than they
            # disagree, and acting on it leaves at most that disagreement.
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
        from anticipate.control.chair import chair_push_velocity

        if self._goal is None:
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
            return self._check_placement(now)
        cmd = chair_push_velocity(self.robot.state().pose, self._goal, self.config.chair)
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
        if self.robot is not None and new_status is Status.INVALID:
            self.robot.stop_base()


class BackAway(RobotBehaviour):
    """Drives the base straight back ``distance`` (odometry of the localization estimate).

    After letting go of a chair's backrest from above, the hands sit right over the backrest: the
    arms would sweep through it on their way home, so the base backs off first.

    Args:
        distance: How far to back off, m.
        speed: Backward speed, m/s (clipped to ``chair.max_lin``).
        timeout: FAILURE ``back_away_blocked`` after this long, s.
    """

    def __init__(self, name: str = "Back away", distance: float = 0.3, speed: float = 0.2,
                 timeout: float = 5.0, config: Config | None = None):
        super().__init__(name, config)
        self.distance = float(distance)
        self.speed = float(speed)
        self.timeout = float(timeout)
        self._start_xy: np.ndarray | None = None
        self._start_time = 0.0

    def initialise(self) -> None:
        super().initialise()
        self._start_xy = np.asarray(self.robot.state().pose[:2], dtype=float).copy()
        self._start_time = self.now()

    def update(self) -> Status:
        moved = float(np.hypot(*(np.asarray(self.robot.state().pose[:2]) - self._start_xy)))
        if moved >= self.distance:
            self.robot.stop_base()
            self.feedback_message = f"backed off {moved:.2f} m"
            return Status.SUCCESS
        if self.now() - self._start_time > self.timeout:
            self.robot.stop_base()
            return self.fail("back_away_blocked", f"backed off only {moved:.2f} m of {self.distance:.2f} m")
        self.robot.set_base_velocity(-min(self.speed, self.config.chair.max_lin), 0.0, 0.0)
        self.feedback_message = f"backing off: {moved:.2f} m"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.robot is not None and new_status is not Status.SUCCESS:
            self.robot.stop_base()


class VerifyChairOnSlot(RobotBehaviour):
    """After letting go and backing off: is the chair on ``/task/slot``, as the sensor network sees it?

    Releasing the backrest can shift the chair by a centimetre or two, and while the robot held it
    the robot hid it from most views; backed off, the robot stands still and the external views
    see the chair where it rests. The leaf waits for the scene model's estimates of
    ``/task/object_id`` stamped after it started: two successive ones agreeing within
    ``chair.perception_agreement`` / ``perception_yaw_agreement``, or by ``chair.verify_timeout``
    the mean of those that came (within ``perception_fallback_spread`` of it).

    SUCCESS when that estimate lies within ``chair.verify_tolerance`` /
    ``verify_yaw_tolerance`` of the slot, when no estimate came (unverified: it stands as the push
    left it), or when it lies beyond ``chair.verify_max_error`` / ``verify_max_yaw_error`` (the
    estimate, or the chair it names, is wrong). Otherwise FAILURE ``chair_off_slot``, with ``/task/pickup_goal`` set to
    the approach pose behind the chair where it now stands (for a re-grasp) and
    ``/task/perceived`` cleared. ``errors`` holds the ``(m, deg)`` errors of the last check.
    """

    def __init__(self, name: str = "Chair on its slot?", config: Config | None = None):
        super().__init__(name, config)
        self._bb = self.bb((Keys.SLOT, Access.READ), (Keys.OBJECT_ID, Access.READ),
                           (Keys.PICKUP_GOAL, Access.WRITE), (Keys.PERCEIVED, Access.WRITE))
        self._start = 0.0
        self._estimates: list[tuple[float, np.ndarray]] = []
        self.errors: tuple[float, float] | None = None

    def initialise(self) -> None:
        super().initialise()
        self._start = self.now()
        self._estimates = []
        self.errors = None

    def _estimate(self) -> np.ndarray | None:
        """The estimate to judge by, or None while waiting (see the class docstring)."""
        cfg = self.config.chair
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        obj = self.robot.scene_model().object(object_id) if object_id else None
        if obj is not None and np.all(np.isfinite(obj.pose)) and obj.stamp >= self._start and (
                not self._estimates or obj.stamp > self._estimates[-1][0]):
            self._estimates.append((float(obj.stamp), np.asarray(obj.pose, float).copy()))
            if len(self._estimates) >= 2:
                a, b = self._estimates[-2][1], self._estimates[-1][1]
                if (float(np.hypot(*(a[:2] - b[:2]))) <= cfg.perception_agreement
                        and abs(angle_diff(a[2], b[2])) <= cfg.perception_yaw_agreement):
                    return b
        if self.now() - self._start < cfg.verify_timeout or not self._estimates:
            return None
        mean, spread, yaw_spread = mean_pose([e[1] for e in self._estimates])
        if spread > cfg.perception_fallback_spread or yaw_spread > cfg.perception_fallback_yaw_spread:
            return np.full(3, np.nan)  # scattered: no judgement
        return mean

    def update(self) -> Status:
        from anticipate.behaviors.layout import placement_errors
        from anticipate.control.chair import chair_approach_pose

        cfg = self.config.chair
        slot = self.get(self._bb, Keys.SLOT)
        if slot is None:
            self.feedback_message = "no slot to check the chair against"
            return Status.SUCCESS
        waited = self.now() - self._start
        estimate = self._estimate()
        if estimate is None and waited < cfg.verify_timeout:
            self.feedback_message = f"looking at the released chair ({waited:.1f} s)"
            return Status.RUNNING
        if estimate is None or not np.all(np.isfinite(estimate)):
            self.feedback_message = "chair left as it stands (no settled estimate after the release)"
            self.emit(self.feedback_message)
            return Status.SUCCESS
        trans, yaw = placement_errors(estimate, slot, ObjectClass.CHAIR)
        self.errors = (trans, yaw)
        if trans <= cfg.verify_tolerance and yaw <= np.degrees(cfg.verify_yaw_tolerance):
            self.feedback_message = f"chair on its slot ({trans:.3f} m, {yaw:.1f} deg)"
            return Status.SUCCESS
        if trans > cfg.verify_max_error or yaw > np.degrees(cfg.verify_max_yaw_error):
            self.feedback_message = (f"chair seen {trans:.2f} m, {yaw:.0f} deg off after the release: "
                                     f"implausible, left as it stands")
            self.emit(self.feedback_message)
            return Status.SUCCESS
        self._bb.set(Keys.PICKUP_GOAL, chair_approach_pose(estimate, cfg.standoff))
        self._bb.set(Keys.PERCEIVED, None)
        return self.fail("chair_off_slot", f"chair {trans:.3f} m, {yaw:.1f} deg off its slot after "
                                           f"the release: grasping it again")
