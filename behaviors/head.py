"""Head leaves: point the head camera."""

from __future__ import annotations

import numpy as np
from py_trees.common import Access

from anticipate.behaviors.common import Keys
from anticipate.behaviors.manipulation import ActionLeaf
from anticipate.behaviors.ports import BlackboardKey, Port, ports
from anticipate.config import Config
from anticipate.furniture import TABLE_SIZE
from anticipate.robot.interface import ActionHandle

__all__ = ["LookAt", "LookAtObject"]


@ports(Port("key", BlackboardKey), Port("height", float, unit="m"))
class LookAt(ActionLeaf):
    """Points the head at the ``(x, y[, theta])`` pose in ``key`` (``map``) at ``height``.

    A missing key is not an error: the head looks 1 m ahead of the base instead.

    Blackboard: reads ``key``.

    Robot: ``look_at(point, "map")``.

    Status: as :class:`~anticipate.behaviors.manipulation.ActionLeaf`: RUNNING while the head
    turns, SUCCESS when it points there, FAILURE with the robot's failure or ``head_failed``.

    Args:
        name: Node name.
        key: Blackboard key of the pose to look at.
        height: Height of the point looked at, m (default: a table top).
        config: Config.
    """

    failure = "head_failed"

    def __init__(self, name: str, key: str, height: float = TABLE_SIZE[2],
                 config: Config | None = None) -> None:
        super().__init__(name, config)
        self.key = key
        self.height = height
        self._bb = self.bb((key, Access.READ))

    def start(self) -> ActionHandle | str:
        target = self.get(self._bb, self.key)
        if target is None:
            return self.robot.look_at(self._ahead(), "map")
        t = np.asarray(target, dtype=float)
        return self.robot.look_at((float(t[0]), float(t[1]), self.height), "map")

    def _ahead(self) -> tuple[float, float, float]:
        pose = self.robot.state().pose
        return (float(pose[0] + np.cos(pose[2])), float(pose[1] + np.sin(pose[2])), self.height)


@ports()
class LookAtObject(LookAt):
    """Points the head at the task's object before perceiving it: at the middle of its height.

    Without the object in the scene model the head looks 1 m ahead of the base, at 0.6 m.

    Blackboard: reads ``/task/object_id``.

    Robot: ``scene_model``, ``look_at(point, "map")``.

    Status: as :class:`LookAt`.
    """

    def __init__(self, name: str = "Look at object", config: Config | None = None) -> None:
        super().__init__(name, Keys.OBJECT_ID, 0.6, config)

    def start(self) -> ActionHandle | str:
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        obj = self.robot.scene_model().object(object_id) if object_id else None
        if obj is None:
            return self.robot.look_at(self._ahead(), "map")
        return self.robot.look_at((float(obj.pose[0]), float(obj.pose[1]), 0.5 * obj.size[2]), "map")
