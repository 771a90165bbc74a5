"""Head leaves: point the head camera."""

from __future__ import annotations

import numpy as np
from py_trees.common import Access

from anticipate.config import Config

from anticipate.behaviors.common import Keys
from anticipate.behaviors.manipulation import ActionLeaf

__all__ = ["LookAt", "LookAtObject"]


class LookAt(ActionLeaf):
    """Points the head at the ``(x, y[, theta])`` pose in ``key`` (``map``) at ``height``.

    A missing key is not an error: the head looks 1 m ahead of the base instead.
    """

    failure = "head_failed"

    def __init__(self, name: str, key: str, height: float = 0.75, config: Config | None = None):
        super().__init__(name, config)
        self.key = key
        self.height = height
        self._bb = self.bb((key, Access.READ))

    def start(self):
        target = self.get(self._bb, self.key)
        if target is None:
            return self.robot.look_at(self._ahead(), "map")
        t = np.asarray(target, dtype=float)
        return self.robot.look_at((float(t[0]), float(t[1]), self.height), "map")

    def _ahead(self) -> tuple[float, float, float]:
        pose = self.robot.state().pose
        return (float(pose[0] + np.cos(pose[2])), float(pose[1] + np.sin(pose[2])), self.height)


class LookAtObject(LookAt):
    """Points the head at the task's object (``/task/object_id``) before perceiving it."""

    def __init__(self, name: str = "Look at object", config: Config | None = None):
        super().__init__(name, Keys.OBJECT_ID, 0.6, config)

    def start(self):
        object_id = self.get(self._bb, Keys.OBJECT_ID)
        obj = self.robot.scene_model().object(object_id) if object_id else None
        if obj is None:
            return self.robot.look_at(self._ahead(), "map")
        return self.robot.look_at((float(obj.pose[0]), float(obj.pose[1]), 0.5 * obj.size[2]), "map")
