"""How the robot side's action servers end a goal without blocking the loop that hosts them.

rclpy runs a goal's execute callback as a task of the executor, and a
``SingleThreadedExecutor`` hands a pending task out first whenever ``spin_once`` starts a fresh
wait (every call whose timeout differs from the previous one's, as a loop spinning until a
deadline makes): an execute callback that waits for the goal's end (a coroutine awaiting a
future) would be re-run on every such call and starve every subscription and service of the
node. So the servers (:mod:`~anticipate.sim.ros2.navigate_server`,
:mod:`~anticipate.sim.ros2.trajectory_servers`) leave an accepted goal in ``ACCEPTED`` (it is
running: it gets feedback and cancel requests) and call ``execute`` only to end it:
:func:`end_goal` executes it with a callback that sets the final state and returns the result,
a task that completes in the next ``spin_once``.
"""

from __future__ import annotations

import collections
from typing import Any

from rclpy.action.server import ServerGoalHandle

__all__ = ["end_goal", "unexpected_execute", "ENDINGS"]

ENDINGS = ("succeeded", "aborted", "canceled")
"""How a goal can end."""

_ENDED: collections.deque[bytes] = collections.deque(maxlen=4096)
"""The ids of the goals ended last (a goal must be executed once)."""


def end_goal(handle: ServerGoalHandle, how: str, result: Any) -> None:
    """Ends the accepted goal ``handle`` as ``how`` (one of :data:`ENDINGS`) with ``result``; the
    executor sends the result at its next ``spin_once``. A goal already ended is left alone."""
    if how not in ENDINGS:
        raise ValueError(f"a goal ends {' or '.join(ENDINGS)}, not {how!r}")
    goal_id = bytes(handle.goal_id.uuid)
    if not handle.is_active or goal_id in _ENDED:
        return
    _ENDED.append(goal_id)

    def finish(goal: ServerGoalHandle) -> Any:
        if how == "canceled" and goal.is_cancel_requested:
            goal.canceled()
        elif how == "succeeded":
            goal.succeed()
        else:
            goal.abort()
        return result

    handle.execute(finish)


def unexpected_execute(handle: ServerGoalHandle) -> Any:
    """The servers' registered execute callback: never called (goals are executed only by
    :func:`end_goal`, with a callback of their own); aborts a goal that something else executed."""
    handle.abort()
    return None
