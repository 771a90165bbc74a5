"""Layout leaves: conditions on the layout L, and removing a filled slot."""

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
from anticipate.geometry import yaw_error_symmetric
from anticipate.scene import Area, ObjectClass, Slot

__all__ = ["LayoutEmpty", "SlotAndObjectAvailable", "UpdateLayout", "placement_errors",
           "placed_object_ids"]


def placed_object_ids(placements: Iterable[Mapping[str, Any]] | None) -> set[str]:
    """Ids of the objects the mission has placed (``/mission/placements`` records).

    They are on their slots, whatever a lagging scene model still shows in a pickup area: the
    tasks never pick them again."""
    return {str(p.get("object")) for p in (placements or []) if p.get("object")}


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

    Objects the mission already placed do not count (:func:`placed_object_ids`).

    Blackboard: reads ``/mission/layout``, ``area_key``, ``/mission/placements``.

    Robot: ``scene_model().objects_of_class``.

    Status:
        * SUCCESS: a slot of ``cls`` is left and an object of ``cls`` with a finite pose is in
          the area (anywhere when the area is None).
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

    def update(self) -> Status:
        layout = self.get(self._bb, Keys.LAYOUT)
        if layout is None or not layout.of_class(self.cls):
            self.feedback_message = f"no {self.cls.value} slot left"
            return Status.FAILURE
        area: Area | None = self.get(self._bb, self.area_key)
        placed = placed_object_ids(self.get(self._bb, Keys.PLACEMENTS))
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

    The record ``{id, object, class, trans_error_m, yaw_error_deg, time}`` holds the errors of
    the object's pose in the scene model against the slot (NaN without a finite pose); the
    leaf emits it as a progress event. The task succeeded, so the failures it recovered from are
    no longer pending.

    Blackboard: reads ``/task/object_id``; writes ``/mission/layout`` (the slot removed),
    ``/mission/placements`` (the record appended), ``/task/slot`` (None), and None to
    ``/mission/failure`` and ``/mission/failure_message``.

    Robot: ``scene_model().object``.

    Status:
        * SUCCESS: the slot was removed.
        * FAILURE: ``no_slot`` without a layout or slot, or when the slot is not in the layout.
    """

    def __init__(self, name: str = "Update layout", config: Config | None = None) -> None:
        super().__init__(name, config)
        self._bb = self.bb((Keys.LAYOUT, Access.WRITE), (Keys.SLOT, Access.WRITE),
                           (Keys.OBJECT_ID, Access.READ), (Keys.PLACEMENTS, Access.WRITE))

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
        obj = self.robot.scene_model().object(object_id) if object_id else None
        record = {"id": slot.slot_id, "object": object_id, "class": ObjectClass(slot.cls).value,
                  "trans_error_m": float("nan"), "yaw_error_deg": float("nan"), "time": self.now()}
        if obj is not None and np.all(np.isfinite(obj.pose)):
            trans, yaw = placement_errors(obj.pose, slot, ObjectClass(slot.cls))
            record["trans_error_m"], record["yaw_error_deg"] = trans, yaw
        placements = list(self.get(self._bb, Keys.PLACEMENTS) or [])
        placements.append(record)
        self._bb.set(Keys.PLACEMENTS, placements)
        self._bb.set(Keys.LAYOUT, layout)
        self._bb.set(Keys.SLOT, None)
        # The task succeeded: failures it recovered from are no longer pending.
        self._mission.set(Keys.FAILURE, None)
        self._mission.set(Keys.FAILURE_MESSAGE, None)
        text = (f"placed {object_id} in slot {slot.slot_id} (error {record['trans_error_m']:.3f} m, "
                f"{record['yaw_error_deg']:.1f} deg); {len(layout)} slots left")
        self.emit(text)
        self.feedback_message = text
        return Status.SUCCESS
