"""Layout leaves: conditions on the layout L, and removing a filled slot; the tables set down
before their slot (the mission's dropped state) and where the next table task fetches them."""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from typing import Any

import numpy as np
from numpy.typing import ArrayLike
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.ports import BlackboardKey, Port, ports
from anticipate.config import Config
from anticipate.furniture import TABLE_SIZE
from anticipate.geometry import yaw_error_symmetric
from anticipate.scene import Area, ObjectClass, SceneModel, Slot

__all__ = ["LayoutEmpty", "SlotAndObjectAvailable", "UpdateLayout", "placement_errors",
           "placed_object_ids", "DROPPED_AREA_MARGIN", "dropped_tables", "task_pickup_area"]

DROPPED_AREA_MARGIN = 0.5
"""The pickup area of a table set down before its slot reaches this far beyond its ends, m."""


def placed_object_ids(placements: Iterable[Mapping[str, Any]] | None) -> set[str]:
    """Ids of the objects the mission has placed (``/mission/placements`` records).

    They are on their slots, whatever a lagging scene model still shows in a pickup area: the
    tasks never pick them again."""
    return {str(p.get("object")) for p in (placements or []) if p.get("object")}


def dropped_tables(dropped: Mapping[str, ArrayLike] | None,
                   placements: Iterable[Mapping[str, Any]] | None) -> dict[str, np.ndarray]:
    """The tables set down before their slot (``/mission/dropped``) that were not placed since,
    with the pose each was last known at."""
    placed = placed_object_ids(placements)
    return {str(k): np.asarray(v, dtype=float) for k, v in (dropped or {}).items() if str(k) not in placed}


def task_pickup_area(area: Area | None, dropped: Mapping[str, ArrayLike] | None,
                     placements: Iterable[Mapping[str, Any]] | None,
                     scene: SceneModel) -> tuple[Area | None, str | None]:
    """Where the next table task picks its table up, and which table it must take.

    A table set down before its slot is fetched again from where it stands (the scene model's
    pose, else the one recorded when it was set down): the task's pickup area is the ground
    around it (its footprint grown by :data:`DROPPED_AREA_MARGIN`, centred on it) and the table
    is that one. Otherwise the mission's pickup area and any table in it (None).

    Args:
        area: The mission's table pickup area.
        dropped: ``/mission/dropped``.
        placements: ``/mission/placements``.
        scene: The scene model.
    """
    for object_id, recorded in sorted(dropped_tables(dropped, placements).items()):
        obj = scene.object(object_id)
        pose = np.asarray(obj.pose, dtype=float) if obj is not None and np.all(np.isfinite(obj.pose)) \
            else recorded
        if not np.all(np.isfinite(pose[:2])):
            continue
        length = float(obj.size[0]) if obj is not None and obj.size else TABLE_SIZE[0]
        half = 0.5 * length + DROPPED_AREA_MARGIN
        x, y = float(pose[0]), float(pose[1])
        square = ((x - half, y - half), (x + half, y - half), (x + half, y + half), (x - half, y + half))
        return Area(f"spot where {object_id} was set down", square), object_id
    return area, None


@ports(condition=True)
class LayoutEmpty(RobotBehaviour):
    """Condition: is the layout filled?

    Blackboard: reads ``/mission/layout``.

    Status:
        * SUCCESS: no slot is left (or there is no layout).
        * FAILURE: slots are left (no named failure).
    """

    def __init__(self, name: str = "Layout empty?", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.LAYOUT, Access.READ))

    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        layout = self.get(self._bb, Keys.LAYOUT)
        left = 0 if layout is None else len(layout)
        self.feedback_message = f"{left} slots left"
        return Status.SUCCESS if left == 0 else Status.FAILURE


@ports(Port("cls", ObjectClass), Port("area_key", BlackboardKey), condition=True)
class SlotAndObjectAvailable(RobotBehaviour):
    """Condition: is there work of class ``cls``, a free slot and an object in the pickup area?

    Objects the mission already placed do not count (:func:`placed_object_ids`); a table set
    down before its slot counts wherever it stands (:func:`task_pickup_area`).

    Blackboard: reads ``/mission/layout``, ``area_key``, ``/mission/placements`` and, for
    tables, ``/mission/dropped``.

    Robot: ``scene_model().objects_of_class``.

    Status:
        * SUCCESS: a slot of ``cls`` is left and an object of ``cls`` with a finite pose is in
          the area (anywhere when the area is None), or a table was set down before its slot.
        * FAILURE: otherwise (no named failure).

    Args:
        name: Node name.
        cls: The object class.
        area_key: Blackboard key of the class's pickup :class:`~anticipate.scene.Area`.
        config: Config.
    """

    def __init__(self, name: str, cls: ObjectClass | str, area_key: str,
                 config: Config | None = None) -> None:
        super().__init__(name, config)
        self.cls = ObjectClass(cls)
        self.area_key = area_key
        self._bb = self.bb((Keys.LAYOUT, Access.READ), (area_key, Access.READ),
                           (Keys.PLACEMENTS, Access.READ))
        if self.cls is ObjectClass.TABLE:  # (only tables are carried, and set down mid-carry)
            self._bb.register_key(Keys.DROPPED, access=Access.READ)

    def update(self) -> Status:
        layout = self.get(self._bb, Keys.LAYOUT)
        if layout is None or not layout.of_class(self.cls):
            self.feedback_message = f"no {self.cls.value} slot left"
            return Status.FAILURE
        area: Area | None = self.get(self._bb, self.area_key)
        placements = self.get(self._bb, Keys.PLACEMENTS)
        if self.cls is ObjectClass.TABLE:
            dropped = dropped_tables(self.get(self._bb, Keys.DROPPED), placements)
            if dropped:
                self.feedback_message = f"{', '.join(sorted(dropped))} set down before its slot: fetch it again"
                return Status.SUCCESS
        placed = placed_object_ids(placements)
        objects = [o for o in self.robot.scene_model().objects_of_class(self.cls)
                   if np.all(np.isfinite(o.pose)) and (area is None or area.contains(o.pose[:2]))
                   and o.object_id not in placed]
        if not objects:
            self.feedback_message = f"no {self.cls.value} in the pickup area"
            return Status.FAILURE
        self.feedback_message = f"{len(objects)} {self.cls.value}(s) for {len(layout.of_class(self.cls))} slot(s)"
        return Status.SUCCESS


def placement_errors(object_pose: ArrayLike, slot: Slot, cls: ObjectClass | str) -> tuple[float, float]:
    """Translation error (m) and yaw error (deg, honouring the class's symmetry) of a placement."""
    pose = np.asarray(object_pose, dtype=float)
    trans = float(np.hypot(pose[0] - slot.x, pose[1] - slot.y))
    yaw = abs(float(yaw_error_symmetric(pose[2], slot.theta, ObjectClass(cls).yaw_symmetry)))
    return trans, math.degrees(yaw)


@ports()
class UpdateLayout(RobotBehaviour):
    """Removes the filled slot ``/task/slot`` from the layout and records the placement.

    The record ``{id, object, class, trans_error_m, yaw_error_deg, time, estimate, checked_by,
    warnings}`` holds the errors against the slot of the pose the check after the release saw
    the object at (``/task/placed_pose``, ``checked_by`` what saw it), else of the object's
    pose in the scene model (``checked_by`` None; NaN without a finite pose), that pose as
    ``estimate`` and the task's warnings; the leaf emits it as a progress event. The task
    succeeded, so the failures it recovered from are no longer pending, and the object is no
    longer one set down before its slot.

    Blackboard: reads ``/task/object_id``, ``/task/placed_pose``, ``/task/placed_by``,
    ``/task/warnings``; writes ``/mission/layout`` (the slot removed), ``/mission/placements``
    (the record appended), ``/mission/dropped`` (the object removed), ``/task/slot`` (None), and
    None to ``/mission/failure`` and ``/mission/failure_message``.

    Robot: ``scene_model().object``.

    Status:
        * SUCCESS: the slot was removed.
        * FAILURE: ``no_slot`` without a layout or slot, or when the slot is not in the layout.
    """

    def __init__(self, name: str = "Update layout", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.LAYOUT, Access.WRITE), (Keys.SLOT, Access.WRITE),
                           (Keys.OBJECT_ID, Access.READ), (Keys.PLACEMENTS, Access.WRITE),
                           (Keys.PLACED_POSE, Access.READ), (Keys.PLACED_BY, Access.READ),
                           (Keys.WARNINGS, Access.READ), (Keys.DROPPED, Access.WRITE))

    def update(self) -> Status:
        layout = self.get(self._bb, Keys.LAYOUT)
        slot = self.get(self._bb, Keys.SLOT)
        if layout is None or slot is None:
            return self.fail("no_slot", "no slot to remove from the layout")
        try:
            layout.remove(slot.slot_id)
        except KeyError:
            return self.fail("no_slot", f"slot {slot.slot_id} is not in the layout")
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        checked = self.get(self._bb, Keys.PLACED_POSE)
        checked_by = self.get(self._bb, Keys.PLACED_BY) if checked is not None else None
        if checked is not None:
            pose = np.asarray(checked, dtype=float)
        else:
            obj = self.robot.scene_model().object(object_id) if object_id else None
            pose = np.asarray(obj.pose, dtype=float) if obj is not None else np.full(3, np.nan)
        warnings = list(self.get(self._bb, Keys.WARNINGS) or [])
        record = {"id": slot.slot_id, "object": object_id, "class": ObjectClass(slot.cls).value,
                  "trans_error_m": float("nan"), "yaw_error_deg": float("nan"), "time": self.now(),
                  "estimate": [float(v) for v in pose[:3]], "checked_by": checked_by,
                  "warnings": warnings}
        if np.all(np.isfinite(pose[:3])):
            trans, yaw = placement_errors(pose, slot, ObjectClass(slot.cls))
            record["trans_error_m"], record["yaw_error_deg"] = trans, yaw
        placements = list(self.get(self._bb, Keys.PLACEMENTS) or [])
        placements.append(record)
        self._bb.set(Keys.PLACEMENTS, placements)
        self._bb.set(Keys.LAYOUT, layout)
        self._bb.set(Keys.SLOT, None)
        dropped = dict(self.get(self._bb, Keys.DROPPED) or {})
        if dropped.pop(str(object_id), None) is not None:
            self._bb.set(Keys.DROPPED, dropped)
        # The task succeeded: failures it recovered from are no longer pending.
        self._mission.set(Keys.FAILURE, None)
        self._mission.set(Keys.FAILURE_MESSAGE, None)
        seen = f", seen by the {checked_by}" if checked_by else ""
        text = (f"placed {object_id} in slot {slot.slot_id} (estimate {record['trans_error_m']:.3f} m, "
                f"{record['yaw_error_deg']:.1f} deg{seen}); {len(layout)} slots left")
        if warnings:
            text += f"; warnings: {'; '.join(warnings)}"
        self.emit(text)
        self.feedback_message = text
        return Status.SUCCESS
