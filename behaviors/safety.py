"""The safety guard: the robot never moves on a stale pose."""

from __future__ import annotations

from collections.abc import Iterator
from typing import Any

import py_trees
from py_trees.common import Access, Status

from anticipate.behaviors.common import Keys
from anticipate.config import Config
from anticipate.robot.interface import RobotInterface

__all__ = ["SafetyGuard"]


class SafetyGuard(py_trees.decorators.Decorator):
    """Holds its subtree while the robot's pose is stale.

    Each tick it checks ``now - state().pose_stamp``. Fresh: the child is ticked and its status is
    passed on. Stale (older than ``safety.stale_state_timeout``): the base is stopped, the child is
    NOT ticked (it keeps its state and resumes when the pose is fresh again) and the guard returns
    RUNNING; stale for longer than ``tree.stale_state_abort``: the child is stopped (its actions
    cancelled) and the guard fails.

    Blackboard: writes ``/mission/failure`` and ``/mission/failure_message`` on the abort.

    Robot: ``now``, ``state().pose_stamp``, ``stop_base`` while stale.

    Status:
        * the child's status while the pose is fresh;
        * RUNNING: stale, for up to ``tree.stale_state_abort``;
        * FAILURE: ``stale_state`` after that.

    Args:
        name: Node name.
        child: The guarded subtree.
        config: Config (a ``config=`` given to the tree's setup replaces it).
    """

    def __init__(self, name: str, child: py_trees.behaviour.Behaviour,
                 config: Config | None = None) -> None:
        super().__init__(name=name, child=child)
        self.config = config or Config()
        self._robot: RobotInterface | None = None
        self._stale_since: float | None = None
        self._bb = self.attach_blackboard_client(name=f"{name}/mission")
        self._bb.register_key(Keys.FAILURE, access=Access.WRITE)
        self._bb.register_key(Keys.FAILURE_MESSAGE, access=Access.WRITE)

    @property
    def robot(self) -> RobotInterface:
        """The robot the tree's setup handed over (RuntimeError before)."""
        if self._robot is None:
            raise RuntimeError(f"{self.name!r} has no robot: call py_trees.trees.setup(root, robot=...) "
                               "before ticking")
        return self._robot

    def setup(self, **kwargs: Any) -> None:
        """Takes ``robot`` (required to tick) and optionally ``config`` from the tree's setup."""
        if kwargs.get("robot") is not None:
            self._robot = kwargs["robot"]
        if kwargs.get("config") is not None:
            self.config = kwargs["config"]

    def initialise(self) -> None:
        self._stale_since = None

    def _stale_for(self) -> float:
        now = self.robot.now()
        age = now - self.robot.state().pose_stamp
        if age <= self.config.safety.stale_state_timeout:
            self._stale_since = None
            return 0.0
        if self._stale_since is None:
            self._stale_since = now
        return max(age, now - self._stale_since)

    def tick(self) -> Iterator[py_trees.behaviour.Behaviour]:
        if self.status != Status.RUNNING:
            self.initialise()
        stale_for = self._stale_for()
        if stale_for <= 0.0:
            yield from self.decorated.tick()
            new_status = self.decorated.status
            self.feedback_message = "state fresh"
        else:
            self.robot.stop_base()
            if stale_for > self.config.tree.stale_state_abort:
                self._bb.set(Keys.FAILURE, "stale_state")
                self._bb.set(Keys.FAILURE_MESSAGE,
                             f"{self.name}: no fresh robot pose for {stale_for:.1f} s")
                self.feedback_message = f"stale state for {stale_for:.1f} s: giving up"
                new_status = Status.FAILURE
            else:
                self.feedback_message = f"stale state for {stale_for:.1f} s: base stopped, holding"
                new_status = Status.RUNNING
        if new_status != Status.RUNNING:
            self.stop(new_status)
        self.status = new_status
        yield self

    def update(self) -> Status:
        return self.decorated.status
