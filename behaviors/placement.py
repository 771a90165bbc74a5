"""Checking a placement where the object rests: the sensor network's estimates taken after the
release, the head camera's when those are missing or put it off its slot.

A placement is recorded only once the object has been seen on its slot after the robot let go
and backed off (the robot no longer hides it): by two agreeing estimates of the sensor network's
scene model stamped after the check began (or, by the timeout, their mean), else by the robot's
own perception of it (the head camera, through the tree's perceiver). An estimate stamped before
the check began is not evidence: a track the sensor network lost keeps its last pose, which may be
metres from where the object is (``docs/architecture.md``, the scene model).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.chair import mean_pose
from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.layout import placement_errors
from anticipate.behaviors.perception import PerceivedObject, Perceiver, onboard_perception
from anticipate.behaviors.ports import Port, ports
from anticipate.config import Config
from anticipate.furniture import FURNITURE_SIZE
from anticipate.geometry import angle_diff, se2_compose
from anticipate.robot.interface import ActionHandle, ActionState
from anticipate.scene import ObjectClass, SceneObject, Slot

__all__ = ["FreshEstimates", "VerifyPlacement"]


class FreshEstimates:
    """The scene model's estimates of one object stamped after a start time, one per stamp.

    Args:
        agreement: Two successive estimates within this distance (and ``yaw_agreement``) have
            settled, m.
        yaw_agreement: ... and within this yaw, rad.
        spread: Estimates farther than this from their mean are too scattered to judge by, m.
        yaw_spread: ... or with a larger yaw difference from it, rad.
    """

    def __init__(self, agreement: float, yaw_agreement: float, spread: float, yaw_spread: float) -> None:
        self.agreement = agreement
        self.yaw_agreement = yaw_agreement
        self.spread = spread
        self.yaw_spread = yaw_spread
        self.start = 0.0
        self.poses: list[NDArray[np.float64]] = []
        self._last_stamp = -math.inf

    def reset(self, start: float) -> None:
        """Forgets the estimates; only those stamped at ``start`` or later count from now."""
        self.start = float(start)
        self.poses = []
        self._last_stamp = -math.inf

    def add(self, obj: SceneObject | None) -> bool:
        """Takes the object's estimate if it is finite, stamped after the start and newer than
        the last one taken; whether it took it."""
        if obj is None or not np.all(np.isfinite(obj.pose)) or obj.stamp < self.start \
                or obj.stamp <= self._last_stamp:
            return False
        self._last_stamp = float(obj.stamp)
        self.poses.append(np.asarray(obj.pose, dtype=float).copy())
        return True

    def settled(self) -> NDArray[np.float64] | None:
        """The last estimate when it agrees with the one before it, else None."""
        if len(self.poses) < 2:
            return None
        a, b = self.poses[-2], self.poses[-1]
        if float(np.hypot(*(a[:2] - b[:2]))) <= self.agreement and \
                abs(angle_diff(a[2], b[2])) <= self.yaw_agreement:
            return b
        return None

    def mean(self) -> NDArray[np.float64] | None:
        """The mean of the estimates taken (circular mean of the yaw), None without any; NaN
        when they scatter beyond ``spread`` / ``yaw_spread`` of it (no judgement)."""
        if not self.poses:
            return None
        mean, spread, yaw_spread = mean_pose(self.poses)
        if spread > self.spread or yaw_spread > self.yaw_spread:
            return np.full(3, np.nan)
        return mean


@ports(Port("tolerance", float, unit="m"), Port("yaw_tolerance", float, unit="rad"),
       Port("timeout", float, unit="s"))
class VerifyPlacement(RobotBehaviour):
    """After letting go and backing off: is ``/task/object_id`` on ``/task/slot``?

    First the sensor network: its estimates of the object stamped after the check began, until
    two successive ones agree within ``chair.perception_agreement`` /
    ``perception_yaw_agreement`` or, by ``timeout``, their mean (within
    ``chair.perception_fallback_spread`` / ``_yaw_spread`` of it). On the slot within
    ``tolerance`` / ``yaw_tolerance``: done. No such estimate, or one off the slot: the object is
    re-perceived with the head camera (the head turned to the slot, then the perceiver on a frame
    taken after it got there) and judged by that. A table off its slot, or seen by nothing, was
    set down before its slot: the next table task fetches it again (``/mission/dropped``), with
    the pose it was seen at (else the slot's).

    Blackboard: reads ``/task/slot``, ``/task/object_id``; writes
    ``/task/placed_pose`` and ``/task/placed_by`` (on SUCCESS), ``/mission/dropped`` (on
    FAILURE, for a table).

    Robot: ``scene_model().object``, ``look_at``, ``state().pose``, and what the perceiver uses
    (:func:`~anticipate.behaviors.perception.onboard_perception`: ``rgbd``).

    Status:
        * RUNNING: while waiting for the estimates, turning the head, perceiving.
        * SUCCESS: an estimate puts the object on its slot (the progress line says which);
          also without a slot to check against.
        * FAILURE: ``placement_off_slot`` (the last estimate puts it farther off its slot than
          the tolerance), ``placement_unverified`` (neither the sensor network nor the head camera
          saw it within ``timeout`` each).

    Args:
        name: Node name.
        tolerance: An estimate farther from the slot is off it: the placement target plus the
            scene model's error of an object at rest, m.
        yaw_tolerance: ... or with a larger yaw error (the class's symmetry honoured), rad.
        timeout: How long each source is waited for, s.
        config: Config.
        perceive: The perceiver of the head camera's check (default
            :func:`~anticipate.behaviors.perception.onboard_perception`).

    Attributes:
        errors: ``(m, deg)`` of the estimate judged by (None before one).
        source: ``sensor network`` or ``head camera``: what saw it (None before).
    """

    def __init__(self, name: str = "Object on its slot?", tolerance: float = 0.08,
                 yaw_tolerance: float = math.radians(4.0), timeout: float = 4.0,
                 config: Config | None = None, perceive: Perceiver | None = None) -> None:
        super().__init__(name, config)
        self.tolerance = float(tolerance)
        self.yaw_tolerance = float(yaw_tolerance)
        self.timeout = float(timeout)
        self.perceive = perceive or onboard_perception
        self._bb = self.bb((Keys.SLOT, Access.READ), (Keys.OBJECT_ID, Access.READ),
                           (Keys.PLACED_POSE, Access.WRITE),
                           (Keys.PLACED_BY, Access.WRITE), (Keys.DROPPED, Access.WRITE))
        cfg = self.config.chair
        self.estimates = FreshEstimates(cfg.perception_agreement, cfg.perception_yaw_agreement,
                                        cfg.perception_fallback_spread, cfg.perception_fallback_yaw_spread)
        self._phase = "network"
        self._phase_start = 0.0
        self._head: ActionHandle | None = None
        self._head_done: float | None = None
        self._off: tuple[NDArray[np.float64], str] | None = None
        self.errors: tuple[float, float] | None = None
        self.source: str | None = None

    def initialise(self) -> None:
        super().initialise()
        self._phase = "network"
        self._phase_start = self.now()
        self.estimates.reset(self._phase_start)
        self._head = None
        self._head_done = None
        self._off = None
        self.errors = None
        self.source = None

    def _network_estimate(self, object_id: str) -> NDArray[np.float64] | None:
        """The sensor network's verdict pose once it has one (NaN: nothing to judge by), else None."""
        self.estimates.add(self.robot.scene_model().object(object_id))
        settled = self.estimates.settled()
        if settled is not None:
            return settled
        if self.now() - self._phase_start < self.timeout:
            return None
        mean = self.estimates.mean()
        return np.full(3, np.nan) if mean is None else mean

    def _target(self, object_id: str, slot: Slot) -> SceneObject:
        """What the head camera looks for: the scene model's object, or one of the slot's class
        standing on the slot when the scene model has lost it."""
        obj = self.robot.scene_model().object(object_id)
        if obj is not None:
            return obj
        cls = ObjectClass(slot.cls)
        return SceneObject(object_id, cls, np.array([slot.x, slot.y, slot.theta]), FURNITURE_SIZE[cls.value])

    def _onboard_estimate(self, object_id: str, slot: Slot) -> NDArray[np.float64] | None:
        """The head camera's pose of the object in ``map`` once it has one (NaN: it saw nothing
        by the timeout), else None; turns the head to the slot first."""
        if self._head is None:
            height = FURNITURE_SIZE[ObjectClass(slot.cls).value][2]
            self._head = self.robot.look_at((slot.x, slot.y, 0.5 * height), "map")
        if self._head.status().state in (ActionState.PENDING, ActionState.RUNNING):
            return None if self.now() - self._phase_start < self.timeout else np.full(3, np.nan)
        if self._head_done is None:
            self._head_done = self.now()
        seen = self.perceive(self.robot, self._target(object_id, slot), self.config, not_before=self._head_done)
        if isinstance(seen, PerceivedObject):
            return se2_compose(self.robot.state().pose, seen.pose_in_base)
        self.feedback_message = f"looking at the slot: {seen}"
        return None if self.now() - self._phase_start < self.timeout else np.full(3, np.nan)

    def _judge(self, pose: NDArray[np.float64], slot: Slot) -> bool:
        """Whether ``pose`` is on ``slot`` (keeps its errors in :attr:`errors`)."""
        trans, yaw = placement_errors(pose, slot, ObjectClass(slot.cls))
        self.errors = (trans, yaw)
        return trans <= self.tolerance and yaw <= math.degrees(self.yaw_tolerance)

    def update(self) -> Status:
        slot = self.get(self._bb, Keys.SLOT)
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        if slot is None or not object_id:
            self.feedback_message = "no slot to check the object against"
            return Status.SUCCESS
        if self._phase == "network":
            estimate = self._network_estimate(object_id)
            if estimate is None:
                self.feedback_message = f"looking at the released {object_id} ({self.now() - self._phase_start:.1f} s)"
                return Status.RUNNING
            if np.all(np.isfinite(estimate)):
                if self._judge(estimate, slot):
                    return self._placed(estimate, "sensor network")
                self._off = (estimate, "sensor network")
                trans, yaw = self.errors or (math.nan, math.nan)
                self.emit(f"{object_id}: the sensor network sees it {trans:.3f} m, {yaw:.1f} deg off "
                          f"slot {slot.slot_id}: looking with the head camera")
            else:
                self.emit(f"{object_id}: no estimate of the sensor network since the release: "
                          f"looking with the head camera")
            self._phase = "onboard"
            self._phase_start = self.now()
        estimate = self._onboard_estimate(object_id, slot)
        if estimate is None:
            return Status.RUNNING
        if np.all(np.isfinite(estimate)):
            if self._judge(estimate, slot):
                return self._placed(estimate, "head camera")
            self._off = (estimate, "head camera")
        return self._not_placed(object_id, slot)

    def terminate(self, new_status: Status) -> None:
        if self._head is not None and not self._head.done:
            self._head.cancel()
        self._head = None

    def _placed(self, pose: NDArray[np.float64], source: str) -> Status:
        self.source = source
        self._bb.set(Keys.PLACED_POSE, np.asarray(pose, dtype=float).copy())
        self._bb.set(Keys.PLACED_BY, source)
        trans, yaw = self.errors or (math.nan, math.nan)
        self.feedback_message = f"on its slot: {trans:.3f} m, {yaw:.1f} deg ({source})"
        return Status.SUCCESS

    def _not_placed(self, object_id: str, slot: Slot) -> Status:
        last = self._off
        cls = ObjectClass(slot.cls)
        if cls is ObjectClass.TABLE:
            dropped = dict(self.get(self._bb, Keys.DROPPED) or {})
            dropped[str(object_id)] = (last[0] if last is not None
                                       else np.array([slot.x, slot.y, slot.theta])).copy()
            self._bb.set(Keys.DROPPED, dropped)
        if last is None:
            return self.fail("placement_unverified",
                             f"neither the sensor network nor the head camera saw {object_id} after "
                             f"the release at slot {slot.slot_id}: not recorded as placed")
        trans, yaw = self.errors or (math.nan, math.nan)
        return self.fail("placement_off_slot",
                         f"{object_id} is {trans:.3f} m, {yaw:.1f} deg off slot {slot.slot_id} "
                         f"(seen by the {last[1]}): not recorded as placed")
