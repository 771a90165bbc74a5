"""Chair leaves: the robot alone grasps the backrest and pushes or pulls the chair to its slot."""

from __future__ import annotations

import numpy as np
from py_trees.common import Access, Status

from anticipate.config import Config
from anticipate.scene import ObjectClass

from anticipate.behaviors.common import Keys, RobotBehaviour

__all__ = ["SelectChair", "PushChairToSlot", "BackAway"]


class SelectChair(RobotBehaviour):
    """Picks the chair in the chair pickup area nearest to the robot and the chair slot nearest
    to that chair; writes ``/task/object_id``, ``/task/slot`` and the approach pose behind the
    backrest as ``/task/pickup_goal``. Fails with ``no_chair_slot`` or ``no_chair_in_pickup_area``.
    """

    def __init__(self, name: str = "Select chair", config: Config | None = None):
        super().__init__(name, config)
        self._bb = self.bb((Keys.LAYOUT, Access.READ), (Keys.CHAIR_AREA, Access.READ),
                           (Keys.OBJECT_ID, Access.WRITE), (Keys.SLOT, Access.WRITE),
                           (Keys.PICKUP_GOAL, Access.WRITE), (Keys.PERCEIVED, Access.WRITE))

    def update(self) -> Status:
        from anticipate.control.chair import chair_approach_pose

        layout = self.get(self._bb, Keys.LAYOUT)
        slots = layout.of_class(ObjectClass.CHAIR) if layout is not None else []
        if not slots:
            return self.fail("no_chair_slot", "no chair slot left in the layout")
        area = self.get(self._bb, Keys.CHAIR_AREA)
        chairs = [c for c in self.robot.scene_model().objects_of_class(ObjectClass.CHAIR)
                  if np.all(np.isfinite(c.pose)) and (area is None or area.contains(c.pose[:2]))]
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
    ``chair_push_velocity``. Fails with ``chair_slipped`` when a gripper lost the backrest for
    ``carry.release_timeout``, ``chair_blocked`` when the distance did not shrink by 5 cm within
    ``nav.progress_timeout``. Writes ``/task/place_goal``.
    """

    def __init__(self, name: str = "Push chair to slot", config: Config | None = None):
        super().__init__(name, config)
        self._bb = self.bb((Keys.SLOT, Access.READ), (Keys.PERCEIVED, Access.READ),
                           (Keys.PLACE_GOAL, Access.WRITE))
        self._goal: np.ndarray | None = None
        self._lost_since: float | None = None
        self._best = (np.inf, 0.0)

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
        cmd = chair_push_velocity(self.robot.state().pose, self._goal, self.config.chair)
        if cmd.reached:
            self.robot.stop_base()
            self.feedback_message = "chair on its slot"
            return Status.SUCCESS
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
