"""Chair release leaves: back off the let-go backrest, then check the chair where it rests."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.layout import placement_errors
from anticipate.behaviors.placement import FreshEstimates
from anticipate.behaviors.ports import Port, ports
from anticipate.config import Config
from anticipate.control.chair import chair_approach_pose
from anticipate.scene import ObjectClass

__all__ = ["BackAway", "VerifyChairOnSlot"]


@ports(Port("distance", float, unit="m"), Port("speed", float, unit="m/s"), Port("timeout", float, unit="s"))
class BackAway(RobotBehaviour):
    """Drives the base straight back ``distance`` (odometry of the localization estimate).

    After letting go of a chair's backrest from above, the hands sit right over the backrest: the
    arms would sweep through it on their way home, so the base backs off first. After placing a
    table it backs off so that the external views see the table where it rests.

    Robot: ``state().pose``, ``set_base_velocity``, ``stop_base`` (also when stopped before
    SUCCESS).

    Status:
        * RUNNING: while backing off.
        * SUCCESS: moved ``distance``.
        * FAILURE: ``back_away_blocked`` after ``timeout``.

    Args:
        name: Node name.
        distance: How far to back off, m.
        speed: Backward speed, m/s (clipped to ``chair.max_lin``).
        timeout: How long it may take, s.
        config: Config.
    """

    def __init__(self, name: str = "Back away", distance: float = 0.3, speed: float = 0.2,
                 timeout: float = 5.0, config: Config | None = None) -> None:
        super().__init__(name, config)
        self.distance = float(distance)
        self.speed = float(speed)
        self.timeout = float(timeout)
        self._start_xy = np.zeros(2)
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
        if self.has_robot and new_status is not Status.SUCCESS:
            self.robot.stop_base()


@ports()
class VerifyChairOnSlot(RobotBehaviour):
    """After letting go and backing off: is the chair on ``/task/slot``, as the sensor network sees it?

    Releasing the backrest can shift the chair, and while the robot held it the robot hid it
    from most views; backed off, the robot stands still and the external views see the chair
    where it rests. The leaf waits for the scene model's estimates of ``/task/object_id``
    stamped after it started: two successive ones agreeing within ``chair.perception_agreement``
    / ``perception_yaw_agreement``, or by ``chair.verify_timeout`` the mean of those that came
    (within ``perception_fallback_spread`` of it).

    Blackboard: reads ``/task/slot``, ``/task/object_id``; on FAILURE writes
    ``/task/pickup_goal`` (the approach pose behind the chair where it now stands, for a
    re-grasp) and ``/task/perceived`` (None); on SUCCESS within the tolerance
    ``/task/placed_pose`` and ``/task/placed_by`` (the estimate it judged by).

    Robot: ``scene_model().object``.

    Status:
        * RUNNING: while waiting for an estimate (at most ``chair.verify_timeout``).
        * SUCCESS: the estimate lies within ``chair.verify_tolerance`` / ``verify_yaw_tolerance``
          of the slot; or no slot or no usable estimate came (unverified: it stands as the push
          left it); or it lies beyond ``chair.verify_max_error`` / ``verify_max_yaw_error`` (the
          estimate, or the chair it names, is wrong).
        * FAILURE: ``chair_off_slot`` otherwise.

    Attributes:
        errors: The ``(m, deg)`` errors of the last check (None before one).
    """

    def __init__(self, name: str = "Chair on its slot?", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.SLOT, Access.READ), (Keys.OBJECT_ID, Access.READ),
                           (Keys.PICKUP_GOAL, Access.WRITE), (Keys.PERCEIVED, Access.WRITE),
                           (Keys.PLACED_POSE, Access.WRITE), (Keys.PLACED_BY, Access.WRITE))
        self._start = 0.0
        cfg = self.config.chair
        self._estimates = FreshEstimates(cfg.perception_agreement, cfg.perception_yaw_agreement,
                                         cfg.perception_fallback_spread, cfg.perception_fallback_yaw_spread)
        self.errors: tuple[float, float] | None = None

    def initialise(self) -> None:
        super().initialise()
        self._start = self.now()
        self._estimates.reset(self._start)
        self.errors = None

    def _estimate(self) -> NDArray[np.float64] | None:
        """The estimate to judge by, or None while waiting (NaN: scattered, no judgement; see
        the class docstring)."""
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        self._estimates.add(self.robot.scene_model().object(object_id) if object_id else None)
        settled = self._estimates.settled()
        if settled is not None:
            return settled
        if self.now() - self._start < self.config.chair.verify_timeout:
            return None
        return self._estimates.mean()

    def update(self) -> Status:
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
            self._bb.set(Keys.PLACED_POSE, np.asarray(estimate, dtype=float).copy())
            self._bb.set(Keys.PLACED_BY, "sensor network")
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
