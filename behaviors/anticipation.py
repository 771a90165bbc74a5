"""Anticipation leaves: Alg. 1 (predicted persons into the cost map) and Alg. 2 (pickup pose)."""

from __future__ import annotations

from typing import Any

import numpy as np
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.layout import placed_object_ids, task_pickup_area
from anticipate.behaviors.ports import ports
from anticipate.config import Config
from anticipate.control.anticipation import anticipatory_cost_points
from anticipate.control.pickup import anticipate_pickup_pose, baseline_pickup_pose
from anticipate.scene import ObjectClass

__all__ = ["ProjectPredictedPersons", "AnticipatePickupPose", "TouchscreenInput"]


@ports()
class ProjectPredictedPersons(RobotBehaviour):
    """Algorithm 1 on every tick: predicted person keypoints -> the robot's local cost map.

    Calls :func:`anticipate.control.anticipation.anticipatory_cost_points` on the scene model's
    persons and hands the ``base_link`` cloud to the robot at most at ``alg1.publish_rate``
    (line 11, publishing). Stopped (INVALID), it clears the cloud.

    Robot: ``scene_model().persons``, ``state().pose``, ``publish_virtual_obstacles``.

    Status:
        * RUNNING: always; it belongs in a Parallel beside the mission.
    """

    def __init__(self, name: str = "Project predicted persons", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._last_publish = -np.inf

    def initialise(self) -> None:
        super().initialise()
        self._last_publish = -np.inf

    def update(self) -> Status:
        now = self.now()
        period = 1.0 / self.config.alg1.publish_rate if self.config.alg1.publish_rate > 0 else 0.0
        if now - self._last_publish + 1e-9 < period:
            return Status.RUNNING
        scene = self.robot.scene_model()
        pose = self.robot.state().pose
        points = anticipatory_cost_points(scene.persons, pose, self.config.alg1, now)
        self.robot.publish_virtual_obstacles(points, now)
        self._last_publish = now
        self.feedback_message = f"{len(points)} predicted points from {len(scene.persons)} persons"
        return Status.RUNNING

    def terminate(self, new_status: Status) -> None:
        if self.has_robot and new_status is Status.INVALID:
            self.robot.publish_virtual_obstacles(np.zeros((0, 3)), self.robot.now())


@ports()
class AnticipatePickupPose(RobotBehaviour):
    """Algorithm 2 on every tick: which table the person lifts, from which side; the robot's goal.

    Calls :func:`anticipate.control.pickup.anticipate_pickup_pose` on the scene model's persons
    and the tables in the area that the mission has not placed yet. The goal is rewritten on every
    tick, so it follows the person who switches side or table; while no person is near the area
    the last goal stays. A table a task set down before its slot is the one table, and the ground
    around it the area (:func:`~anticipate.behaviors.layout.task_pickup_area`): it is fetched
    again.

    Blackboard: reads ``/mission/table_pickup_area``, ``/mission/placements``,
    ``/mission/dropped``; writes ``/task/pickup_goal``, ``/task/object_id``, ``/task/side``,
    ``/task/person_id``.

    Robot: ``scene_model()``, ``state().pose`` and ``.velocity``.

    Status:
        * RUNNING: while the robot is not yet at the goal, or no person is near the area.
        * SUCCESS: the decision says done (the robot is at the goal and still; lines 12-13).
        * FAILURE: ``no_pickup_area`` (the area unset), ``person_lost`` after
          ``tree.person_wait_timeout`` without a person near the area.
    """

    def __init__(self, name: str = "Anticipate pickup pose", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.TABLE_AREA, Access.READ), (Keys.PICKUP_GOAL, Access.WRITE),
                           (Keys.OBJECT_ID, Access.WRITE), (Keys.SIDE, Access.WRITE),
                           (Keys.PERSON_ID, Access.WRITE), (Keys.PLACEMENTS, Access.READ),
                           (Keys.DROPPED, Access.READ))
        self._lost_since: float | None = None

    def initialise(self) -> None:
        super().initialise()
        self._lost_since = None

    def update(self) -> Status:
        area = self.get(self._bb, Keys.TABLE_AREA)
        if area is None:
            return self.fail("no_pickup_area", f"{Keys.TABLE_AREA} is not set")
        scene = self.robot.scene_model()
        state = self.robot.state()
        placements = self.get(self._bb, Keys.PLACEMENTS)
        placed = placed_object_ids(placements)
        area, dropped = task_pickup_area(area, self.get(self._bb, Keys.DROPPED), placements, scene)
        assert area is not None  # the mission's area was given
        tables = [t for t in scene.objects_of_class(ObjectClass.TABLE)
                  if t.object_id not in placed and (dropped is None or t.object_id == dropped)]
        decision = anticipate_pickup_pose(scene.persons, tables, area, state.pose, state.velocity,
                                          self.config.pickup)
        if decision is None:
            now = self.now()
            if self._lost_since is None:
                self._lost_since = now
            if now - self._lost_since > self.config.tree.person_wait_timeout:
                return self.fail("person_lost",
                                 f"no person near {area.name} for {now - self._lost_since:.0f} s")
            self.feedback_message = f"no person near {area.name}: holding the last goal"
            return Status.RUNNING
        self._lost_since = None
        self._bb.set(Keys.PICKUP_GOAL, np.asarray(decision.goal, dtype=float).copy())
        self._bb.set(Keys.OBJECT_ID, decision.table_id)
        self._bb.set(Keys.SIDE, int(decision.side))
        self._bb.set(Keys.PERSON_ID, int(decision.person_id))
        side = "+x" if decision.side > 0 else "-x"
        if decision.done:
            self.feedback_message = f"at the {side} end of {decision.table_id}"
            self.emit(f"at the pickup pose: {decision.table_id}, {side} end, with person {decision.person_id}")
            return Status.SUCCESS
        self.feedback_message = (f"{decision.table_id}, {side} end: {decision.pos_error:.2f} m, "
                                 f"{np.degrees(decision.yaw_error):.0f} deg to go")
        return Status.RUNNING


@ports()
class TouchscreenInput(RobotBehaviour):
    """Baseline (no anticipation): waits for the person's touchscreen entry of table and side.

    An entry names a table and either a side or the point of the end the robot takes
    (``end_xy``, turned into a side in the perceived table's frame). Usable when the table is a
    table of the scene model inside the table pickup area (or there is no area); its goal is
    :func:`anticipate.control.pickup.baseline_pickup_pose`.

    Blackboard: reads ``/mission/table_pickup_area``; writes ``/task/pickup_goal``,
    ``/task/object_id``, ``/task/side`` and ``/task/person_id`` (None).

    Robot: ``touchscreen_input``, ``scene_model().object``.

    Status:
        * RUNNING: while no usable entry came.
        * SUCCESS: a usable entry came.
        * FAILURE: ``no_touchscreen_input`` after ``tree.person_wait_timeout``.
    """

    def __init__(self, name: str = "Touchscreen input", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.TABLE_AREA, Access.READ), (Keys.PICKUP_GOAL, Access.WRITE),
                           (Keys.OBJECT_ID, Access.WRITE), (Keys.SIDE, Access.WRITE),
                           (Keys.PERSON_ID, Access.WRITE))
        self._start = 0.0

    def initialise(self) -> None:
        super().initialise()
        self._start = self.now()

    def update(self) -> Status:
        waited = self.now() - self._start
        entry = self.robot.touchscreen_input()
        area = self.get(self._bb, Keys.TABLE_AREA)
        if entry is not None:
            scene = self.robot.scene_model()
            table = scene.object(str(entry.get("table")))
            side: Any = entry.get("side")
            end = entry.get("end_xy")
            if table is not None and end is not None and np.all(np.isfinite(np.asarray(end, float))):
                # The entry's end as a point: the side in the perceived table's own frame.
                n_t = np.array([np.cos(table.pose[2]), np.sin(table.pose[2])])
                side = 1 if float(n_t @ (np.asarray(end, float)[:2] - table.pose[:2])) >= 0.0 else -1
            usable = (table is not None and table.cls is ObjectClass.TABLE and side in (1, -1)
                      and (area is None or area.contains(table.pose[:2])))
            if usable and table is not None:
                self._bb.set(Keys.PICKUP_GOAL, baseline_pickup_pose(table, int(side), self.config.pickup))
                self._bb.set(Keys.OBJECT_ID, table.object_id)
                self._bb.set(Keys.SIDE, int(side))
                self._bb.set(Keys.PERSON_ID, None)
                self.feedback_message = f"entered: {table.object_id}, side {int(side):+d}"
                self.emit(f"touchscreen: {table.object_id}, side {int(side):+d} after {waited:.1f} s")
                return Status.SUCCESS
        if waited > self.config.tree.person_wait_timeout:
            return self.fail("no_touchscreen_input",
                             f"nobody entered a table on the touchscreen for {waited:.0f} s")
        self.feedback_message = f"waiting for the touchscreen entry ({waited:.0f} s)"
        return Status.RUNNING
