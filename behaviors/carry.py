"""Collaborative carrying: Algorithm 3 on every tick while the arms are compliant."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.perception import PerceivedObject
from anticipate.behaviors.ports import Port, ports
from anticipate.config import Config
from anticipate.control.carried_object import held_object_offset, partner_holds_table, table_offset_from_grasps
from anticipate.control.carry import CarryController
from anticipate.control.placement import object_in_base, robot_goal_for_slot, update_goal
from anticipate.geometry import fold_pi, se2_compose
from anticipate.robot.interface import RobotInterface, RobotState
from anticipate.scene import Layout, ObjectClass, Person, Slot

__all__ = ["CarryCompliant", "ReportCarryFailure", "ee_positions", "far_end_person"]


def ee_positions(robot: RobotInterface, state: RobotState | None = None) -> dict[str, NDArray[np.float64]]:
    """End-effector positions ``(3,)`` in ``base_link`` by arm (from ``state``, a
    :class:`~anticipate.robot.interface.RobotState` of this instant, when given: saves a copy)."""
    state = robot.state() if state is None else state
    return {arm: state.ee_position(arm) for arm in robot.arms}


@ports(Port("anticipation", bool), Port("cls", ObjectClass))
class CarryCompliant(RobotBehaviour):
    """Carries the object with the person: Algorithm 3 through
    :class:`~anticipate.control.carry.CarryController`.

    Each tick: the goal is the robot pose that puts the object on the layout slot nearest to the
    robot among those that block no other free slot's way from the pickup area (``update_goal``,
    line 2, with :func:`~anticipate.control.placement.fillable_slots`); the head looks at it
    (line 3); the controller turns the hands' displacement from where they were at the start
    (``x_ee,init``) plus the pull toward the goal into a base velocity. Where the object sits in
    the hands is the perceived pose (for a table: from the near edge it is held by), moved with
    the compliant hands. The base is stopped on every exit.

    The co-carrier is exempt from the robot's speed-and-separation guard while the carry runs
    (``set_separation_exempt``, cleared on every exit; nobody else is): the person at the
    carried object's far end (:func:`far_end_person`, looked for again whenever that track is
    gone from the scene model: a partner's track may be re-created). A guard that stops the base
    for someone else leaves the carry running: the base stands, the arms stay compliant, and the
    carry goes on once that person is clear.

    Baseline (``anticipation=False``): no goal term and no direct approach; the slot is the one
    nearest to the carried object, and the carry ends when the person's hands have been at rest
    for ``tree.baseline_rest_time`` with the object within ``tree.baseline_slot_radius`` of it.

    Blackboard: reads ``/mission/layout``, ``/task/perceived``, ``/task/object_id`` and the
    class's pickup area; writes ``/task/slot`` and ``/task/place_goal`` on every tick.

    Robot: ``state()``, ``scene_model()``, ``grasp_detected``, ``set_base_velocity``,
    ``stop_base``, ``look_at`` (at most every ``tree.look_at_period`` unless the goal moved),
    ``set_separation_exempt``.

    Status:
        * RUNNING: while carrying (or holding still while the load is off the hands for less than
          ``carry.release_timeout``).
        * SUCCESS: the controller says ``reached``, or the partner set its end down at the slot
          (``set_down``), or (baseline) the hands rested at the slot.
        * FAILURE: ``co_carrier_released`` (the partner let go: the grasp, the partner's hands or
          the load lost for ``carry.release_timeout``), ``no_slot`` (no slot of the class left),
          ``object_unknown`` (no perception and no scene-model pose of the object).
          :attr:`last_failure` keeps it for :class:`ReportCarryFailure`.

    Args:
        name: Node name.
        config: Config.
        anticipation: The paper's goal anticipation (True) or the baseline (False).
        cls: Class of the carried object.
    """

    LOOK_MOVE = 0.2
    """A goal that moved this far is looked at again at once, m."""

    def __init__(self, name: str = "Carry compliant", config: Config | None = None,
                 anticipation: bool = True, cls: ObjectClass | str = ObjectClass.TABLE) -> None:
        super().__init__(name, config)
        self.anticipation = anticipation
        self.cls = ObjectClass(cls)
        self._area_key = Keys.TABLE_AREA if self.cls is ObjectClass.TABLE else Keys.CHAIR_AREA
        self._bb = self.bb((Keys.LAYOUT, Access.READ), (Keys.PERCEIVED, Access.READ),
                           (Keys.OBJECT_ID, Access.READ), (Keys.SLOT, Access.WRITE),
                           (Keys.PLACE_GOAL, Access.WRITE), (self._area_key, Access.READ))
        self.controller: CarryController | None = None
        self._offset: NDArray[np.float64] | None = None
        self._look: tuple[float, NDArray[np.float64]] | None = None
        self._rest_since: float | None = None
        self.last_failure: tuple[str, str] | None = None
        self._partner_seen = False
        self._unheld_since: float | None = None
        self._length: float | None = None
        self.last_object_pose: NDArray[np.float64] | None = None
        """Where the carried object was at the last tick, ``map`` (the robot pose and the held
        offset)."""
        self.partner: int | None = None
        """The co-carrier's track, exempt from the separation guard while the carry runs."""

    def initialise(self) -> None:
        super().initialise()
        self.controller = CarryController(self.config.carry, use_goal=self.anticipation)
        self.controller.start(ee_positions(self.robot), self.now())
        self.last_object_pose = None
        perceived = self.get(self._bb, Keys.PERCEIVED)
        obj = self.robot.scene_model().object(self.get(self._bb, Keys.OBJECT_ID) or "")
        if perceived is not None:
            self._offset = np.asarray(perceived.pose_in_base, dtype=float).copy()
        elif obj is not None:
            self._offset = object_in_base(self.robot.state().pose, obj.pose)
        else:
            self._offset = None
        self._look = None
        self._rest_since = None
        self.last_failure = None
        self.partner = None
        self._partner_seen = False
        self._unheld_since = None
        self._length = float(obj.size[0]) if obj is not None and obj.size else None
        if self._length is None and self.cls is ObjectClass.TABLE:
            self._length = self.config.carry.table_length
        if perceived is not None and self.cls is ObjectClass.TABLE and self._offset is not None:
            self._offset = self._table_offset(perceived, self._offset)

    def _table_offset(self, perceived: PerceivedObject, offset: NDArray[np.float64]) -> NDArray[np.float64]:
        """The table's pose in ``base_link`` from the near edge it is held by (see
        :func:`~anticipate.control.carried_object.table_offset_from_grasps`); the perceived centre
        when the two disagree by more than ``carry.edge_offset_max_jump``."""
        if self._length is None:
            return offset
        edge = table_offset_from_grasps(perceived.grasp_poses, self._length,
                                        self.config.perception.grasp_inset)
        if edge is None:
            return offset
        # Same yaw convention as the perceived pose (the table is symmetric under a half turn).
        if abs(fold_pi(edge[2] - offset[2] + np.pi / 2) - np.pi / 2) > np.pi / 4:
            return offset
        d_yaw = float(np.remainder(edge[2] - offset[2] + np.pi / 2, np.pi) - np.pi / 2)
        edge[2] = offset[2] + d_yaw
        if float(np.hypot(*(edge[:2] - offset[:2]))) > self.config.carry.edge_offset_max_jump:
            return offset
        return edge

    def _partner_holding(self, object_pose: NDArray[np.float64], robot_pose: NDArray[np.float64]) -> bool:
        """Whether the scene model shows a person's hand at the far end of the carried object.

        Unknown (no person tracked, the object's size unknown, or the partner's wrists hidden
        from the cameras while it stands at the far end) counts as holding: the grasp
        and the hands' drop (``carry.release_drop``) still tell a partner who let go. Once a
        partner has been seen holding, losing the hands for ``carry.release_timeout`` is a
        release.
        """
        model = self.robot.scene_model()
        persons = list(getattr(model, "persons", None) or [])
        if not persons or self._length is None:
            return True
        holding = partner_holds_table(persons, object_pose, self._length, robot_pose[:2],
                                      self.config.carry.partner_hand_distance,
                                      occluded_within=self.config.carry.partner_body_distance)
        self._partner_seen = self._partner_seen or holding
        return holding or not self._partner_seen

    def _exempt_partner(self, object_pose: NDArray[np.float64], robot_pose: NDArray[np.float64]) -> None:
        """Keeps the co-carrier (:attr:`partner`) exempt from the separation guard."""
        persons = list(getattr(self.robot.scene_model(), "persons", None) or [])
        if self.partner is None or all(p.track_id != self.partner for p in persons):
            found = far_end_person(persons, object_pose, self._length, robot_pose[:2],
                                   self.config.carry.partner_body_distance)
            self.partner = found if found is not None else self.partner
        self.robot.set_separation_exempt(() if self.partner is None else (self.partner,))

    def _look_at(self, point: NDArray[np.float64] | None) -> None:
        if point is None:
            return
        point = np.asarray(point, dtype=float)
        now = self.now()
        if (self._look is None or now - self._look[0] > self.config.tree.look_at_period
                or np.hypot(*(point[:2] - self._look[1][:2])) > self.LOOK_MOVE):
            self.robot.look_at(point, "map")
            self._look = (now, point)

    def _slot_nearest_to_object(self, layout: Layout | None, robot_pose: NDArray[np.float64],
                                offset: NDArray[np.float64]) -> tuple[Slot, NDArray[np.float64]] | None:
        """Baseline: the slot nearest to where the person has brought the object, and its goal."""
        if layout is None or not np.all(np.isfinite(robot_pose)):
            return None
        slots = layout.of_class(self.cls)
        if not slots:
            return None
        obj = se2_compose(robot_pose, offset)
        slot = min(slots, key=lambda s: float(np.hypot(s.x - obj[0], s.y - obj[1])))
        return slot, robot_goal_for_slot(slot, offset, robot_pose)

    def update(self) -> Status:
        controller = self.controller
        assert controller is not None and controller.ee_init is not None  # initialise started it
        if self._offset is None:
            self.robot.stop_base()
            return self.fail("object_unknown", "no perception of the carried object")
        layout = self.get(self._bb, Keys.LAYOUT)
        state = self.robot.state()
        hands = ee_positions(self.robot, state)
        # Where the compliant hands hold the object now (it moves with them in the grippers).
        offset = held_object_offset(self._offset, controller.ee_init, hands)
        if offset is None:
            offset = self._offset
        if self.anticipation:
            area = self.get(self._bb, self._area_key)
            origin = area.centre if area is not None else None
            found = (update_goal(layout, state.pose, offset, self.cls, origin=origin,
                                 half_width=self.config.carry.approach_half_width)
                     if layout is not None else None)
        else:
            found = self._slot_nearest_to_object(layout, state.pose, offset)
        if found is None:
            self.robot.stop_base()
            return self.fail("no_slot", f"no {self.cls.value} slot left in the layout")
        slot, goal = found
        self._bb.set(Keys.SLOT, slot)
        self._bb.set(Keys.PLACE_GOAL, np.asarray(goal, dtype=float).copy())
        grasp_ok = all(self.robot.grasp_detected(arm) for arm in self.robot.arms)
        obj = se2_compose(state.pose, offset)
        self.last_object_pose = obj
        self._exempt_partner(obj, state.pose)
        near = float(np.hypot(obj[0] - slot.x, obj[1] - slot.y)) < self.config.tree.baseline_slot_radius
        holding = self._partner_holding(obj, state.pose)
        if holding:
            self._unheld_since = None
        elif self._unheld_since is None:
            self._unheld_since = self.now()
        set_down = (self._unheld_since is not None and near
                    and self.now() - self._unheld_since >= self.config.carry.partner_done_time)
        # A partner who lets go at the slot has set its end down (the baseline's end, or a person
        # who gives the table up there); anywhere else it released the table mid-carry.
        step = controller.step(self.now(), hands, state.pose,
                                    goal if self.anticipation else None, grasp_ok,
                                    partner_holding=holding or near, partner_done=set_down)
        self.robot.set_base_velocity(*(float(v) for v in step.velocity))
        self._look_at(step.look_at if self.anticipation else None)
        dist = float(np.hypot(*(np.asarray(goal)[:2] - state.pose[:2])))
        if step.state == "reached":
            self.robot.stop_base()
            self.feedback_message = f"at the goal of slot {slot.slot_id}"
            self.emit(f"carried to slot {slot.slot_id}: placing")
            return Status.SUCCESS
        if step.state == "released":
            self.robot.stop_base()
            return self.fail("co_carrier_released",
                             f"the person let go {dist:.1f} m from slot {slot.slot_id}")
        if step.state == "set_down":
            self.robot.stop_base()
            self.feedback_message = f"the person set the table down at slot {slot.slot_id}"
            self.emit(f"set down with the person at slot {slot.slot_id}: placing")
            return Status.SUCCESS
        if not self.anticipation:
            hands_at_rest = step.command is not None and step.command.branch == "idle"
            if hands_at_rest and near:
                if self._rest_since is None:
                    self._rest_since = self.now()
                if self.now() - self._rest_since >= self.config.tree.baseline_rest_time:
                    self.robot.stop_base()
                    self.feedback_message = f"set down at slot {slot.slot_id}"
                    return Status.SUCCESS
            else:
                self._rest_since = None
        branch = step.command.branch if step.command is not None else step.state
        self.feedback_message = f"{branch}: {dist:.2f} m to slot {slot.slot_id}"
        return Status.RUNNING

    def fail(self, failure: str, message: str) -> Status:
        self.last_failure = (failure, message)
        return super().fail(failure, message)

    def terminate(self, new_status: Status) -> None:
        if not self.has_robot:
            return
        self.robot.set_separation_exempt(())
        if new_status is Status.INVALID:
            self.robot.stop_base()


def far_end_person(persons: Sequence[Person], object_pose: ArrayLike, length: float | None,
                   robot_xy: ArrayLike, within: float) -> int | None:
    """The track of the person whose nearest keypoint is nearest to the midpoint of the carried
    object's far end edge (the end away from the robot), within ``within`` m; None without one
    (or without the object's ``length``)."""
    pose = np.asarray(object_pose, dtype=float).reshape(-1)
    rxy = np.asarray(robot_xy, dtype=float).reshape(-1)[:2]
    if length is None or pose.size < 3 or not (np.all(np.isfinite(pose[:3])) and np.all(np.isfinite(rxy))):
        return None
    axis = np.array([np.cos(pose[2]), np.sin(pose[2])])
    far = max((pose[:2] + 0.5 * length * axis, pose[:2] - 0.5 * length * axis),
              key=lambda e: float(np.hypot(*(e - rxy))))
    best: tuple[float, int] | None = None
    for person in persons:
        kp = np.asarray(person.keypoints, dtype=float).reshape(-1, 3)[:, :2]
        kp = kp[np.all(np.isfinite(kp), axis=1)]
        if len(kp):
            d = float(np.min(np.hypot(*(kp - far).T)))
            if d <= within and (best is None or d < best[0]):
                best = (d, int(person.track_id))
    return None if best is None else best[1]


@ports(Port("carry", CarryCompliant))
class ReportCarryFailure(RobotBehaviour):
    """Fails with the failure of ``carry`` (a :class:`CarryCompliant`), once the arms have let go.

    The release after a failed carry may itself fail (the partner's let-go left the arms where
    a retract cannot plan): the run still ends with the carry's reason (``co_carrier_released``).
    A table the partner let go of before its slot was set down there: the next table task
    fetches it again (``/mission/dropped``, with where the carry last had it, else where the
    scene model has it).

    Blackboard: reads ``/task/object_id``; writes ``/mission/failure`` and
    ``/mission/failure_message`` (the carry's), ``/mission/dropped`` (after
    ``co_carrier_released``).

    Status:
        * FAILURE: always; with the carry's failure when it had one, else passing the pending
          one on.

    Args:
        name: Node name.
        carry: The carry leaf whose :attr:`CarryCompliant.last_failure` to report.
        config: Config.
    """

    def __init__(self, name: str, carry: CarryCompliant, config: Config | None = None) -> None:
        super().__init__(name, config)
        self.carry = carry
        self._bb = self.bb((Keys.OBJECT_ID, Access.READ), (Keys.DROPPED, Access.WRITE))

    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        failure = getattr(self.carry, "last_failure", None)
        if failure is None:
            self.feedback_message = "passing the failure on"
            return Status.FAILURE
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        if failure[0] == "co_carrier_released" and object_id and self.carry.cls is ObjectClass.TABLE:
            pose = self.carry.last_object_pose
            seen = self.robot.scene_model().object(object_id)
            if pose is None and seen is not None:
                pose = np.asarray(seen.pose, dtype=float)
            dropped = dict(self.get(self._bb, Keys.DROPPED) or {})
            dropped[str(object_id)] = np.full(3, np.nan) if pose is None else np.asarray(pose, float).copy()
            self._bb.set(Keys.DROPPED, dropped)
            self.emit(f"{object_id} set down before its slot: the next table task fetches it again")
        return self.fail(*failure)
