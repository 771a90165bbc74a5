"""The blackboard a mission starts from: what the runtime writes before the first tick.

The mission tree itself is a file (``trees/xml/mission.xml``, loaded by
:func:`anticipate.trees.builtin.load_builtin`); this is the state it starts from.
"""

from __future__ import annotations

from typing import Any

from anticipate.behaviors.common import Keys
from anticipate.scene import Area, Layout

__all__ = ["mission_blackboard"]


def mission_blackboard(layout: Layout, table_area: Area | None = None,
                       chair_area: Area | None = None) -> dict[str, Any]:
    """The blackboard a mission starts from (``MissionRunner(blackboard_init=...)``).

    Args:
        layout: :class:`~anticipate.scene.Layout` (copied: the mission removes filled slots).
        table_area: :class:`~anticipate.scene.Area` A_pick^table.
        chair_area: :class:`~anticipate.scene.Area` A_pick^chair.
    """
    return {Keys.LAYOUT: layout.copy(), Keys.TABLE_AREA: table_area, Keys.CHAIR_AREA: chair_area,
            Keys.PLACEMENTS: [], Keys.FAILURE: None, Keys.FAILURE_MESSAGE: None, Keys.EVENTS: [],
            Keys.DROPPED: {}}
