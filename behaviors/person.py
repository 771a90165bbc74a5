"""Person leaves: wait for the co-worker to come to the pickup area (or to the table a task set
down before its slot)."""

from __future__ import annotations

import numpy as np
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys, RobotBehaviour
from anticipate.behaviors.layout import task_pickup_area
from anticipate.behaviors.ports import BlackboardKey, Port, ports
from anticipate.config import Config
from anticipate.control.pickup import select_person

__all__ = ["WaitForPerson"]


@ports(Port("area_key", BlackboardKey), Port("timeout", float, unit="s"))
class WaitForPerson(RobotBehaviour):
    """Waits until a tracked person stands within ``pickup.tau_p`` of the area's centre.

    The same selection as Algorithm 2, line 3 (the person closest to the area's centre,
    :func:`anticipate.control.pickup.select_person`). When a table was set down before its slot
    the area is the ground around it (:func:`~anticipate.behaviors.layout.task_pickup_area`):
    the task fetches it again.

    Blackboard: reads ``area_key``, ``/mission/dropped``, ``/mission/placements``; writes
    ``/task/person_id``.

    Robot: ``scene_model().persons``.

    Status:
        * RUNNING: while nobody is near the area.
        * SUCCESS: a person is within ``pickup.tau_p`` of its centre.
        * FAILURE: ``no_pickup_area`` (``area_key`` unset), ``person_never_came`` after
          ``timeout`` seconds.

    Args:
        name: Node name.
        area_key: Blackboard key of the pickup :class:`~anticipate.scene.Area`.
        config: Config.
        timeout: Seconds to wait (default ``tree.person_wait_timeout``).
    """

    def __init__(self, name: str = "Wait for person", area_key: str = Keys.TABLE_AREA,
                 config: Config | None = None, timeout: float | None = None) -> None:
        super().__init__(name, config)
        self.area_key = area_key
        self.timeout = timeout
        self._bb = self.bb((area_key, Access.READ), (Keys.PERSON_ID, Access.WRITE),
                           (Keys.DROPPED, Access.READ), (Keys.PLACEMENTS, Access.READ))
        self._start = 0.0

    def initialise(self) -> None:
        super().initialise()
        self._start = self.now()

    def update(self) -> Status:
        area = self.get(self._bb, self.area_key)
        if area is None:
            return self.fail("no_pickup_area", f"{self.area_key} is not set")
        timeout = self.config.tree.person_wait_timeout if self.timeout is None else self.timeout
        waited = self.now() - self._start
        scene = self.robot.scene_model()
        area, _ = task_pickup_area(area, self.get(self._bb, Keys.DROPPED),
                                   self.get(self._bb, Keys.PLACEMENTS), scene)
        assert area is not None  # the mission's area was given
        person = select_person(scene.persons, area, self.config.pickup.tau_p)
        if person is not None:
            self._bb.set(Keys.PERSON_ID, int(person.track_id))
            d = float(np.hypot(*(np.asarray(person.root)[:2] - area.centre[:2])))
            self.feedback_message = f"person {person.track_id} at {area.name} ({d:.1f} m from its centre)"
            self.emit(f"table task: person {person.track_id} is at the {area.name}")
            return Status.SUCCESS
        if waited > timeout:
            return self.fail("person_never_came",
                             f"nobody came to {area.name} within {timeout:.0f} s")
        self.feedback_message = f"waiting for the person at {area.name} ({waited:.0f} s)"
        return Status.RUNNING
