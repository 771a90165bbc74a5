"""Shared base of every leaf behavior: the robot interface, the config, named failures.

Leaves are non-blocking py_trees behaviours: ``initialise`` starts work on the robot, ``update``
polls it and returns a status, ``terminate`` cancels what ``initialise`` started (and only that).
They see the world only through :class:`anticipate.robot.interface.RobotInterface` and the
scene model, so one tree runs on the PyBullet backend, on the ROS 2 backend and on the scripted
test world alike.

The robot is handed to every leaf by the tree's setup (``py_trees.trees.setup(root, robot=r)``),
so trees can be built, shown and inspected without a robot. The config is given at construction
(the builders pass theirs); a ``config=`` given to setup replaces it.

Blackboard keys are listed in :class:`Keys`. A leaf that fails for a reason the user must know
stores the reason's stable name in ``/mission/failure`` (and a sentence in
``/mission/failure_message``): the runner reports it as the mission's ``status``.
"""

from __future__ import annotations

import typing

import py_trees
from py_trees.common import Access, Status

from anticipate.config import Config

if typing.TYPE_CHECKING:  # pragma: no cover
    from anticipate.robot.interface import RobotInterface

__all__ = ["Keys", "TASK_KEYS", "RobotBehaviour", "Wait", "Fail", "ClearTask", "Status"]


class Keys:
    """Blackboard keys shared by leaves, trees and the runner (absolute names)."""

    FAILURE = "/mission/failure"
    """Stable name of the last named failure (str), e.g. ``no_progress``, ``co_carrier_released``."""
    FAILURE_MESSAGE = "/mission/failure_message"
    """A sentence for the user about that failure (str)."""
    EVENTS = "/mission/events"
    """Progress lines the runner drains after every tick and hands to ``on_event`` (list[str])."""
    LAYOUT = "/mission/layout"
    """The target layout L still to fill (:class:`anticipate.scene.Layout`)."""
    TABLE_AREA = "/mission/table_pickup_area"
    """A_pick^table (:class:`anticipate.scene.Area`)."""
    CHAIR_AREA = "/mission/chair_pickup_area"
    """A_pick^chair (:class:`anticipate.scene.Area`)."""
    PLACEMENTS = "/mission/placements"
    """Placements so far: list of dicts (slot, object, class, trans_error_m, yaw_error_deg, time)."""
    OBJECT_ID = "/task/object_id"
    """Id of the object the current task handles (str)."""
    SIDE = "/task/side"
    """Side of the table the robot grasps: +1 along the table's x-axis, -1 opposite (int)."""
    PERSON_ID = "/task/person_id"
    """Track id of the person the current task works with (int or None)."""
    PICKUP_GOAL = "/task/pickup_goal"
    """Robot pose ``(x, y, theta)`` in ``map`` to pick the object up from (ndarray)."""
    PERCEIVED = "/task/perceived"
    """The onboard perception of the object (:class:`behaviors.perception.PerceivedObject`)."""
    SLOT = "/task/slot"
    """The layout slot the current object goes to (:class:`anticipate.scene.Slot`)."""
    PLACE_GOAL = "/task/place_goal"
    """Robot pose in ``map`` that puts the object on the slot (ndarray)."""
    NAV_GOAL = "/task/nav_goal"
    """Goal of a generic navigation subtree (ndarray)."""


TASK_KEYS: tuple[str, ...] = (Keys.OBJECT_ID, Keys.SIDE, Keys.PERSON_ID, Keys.PICKUP_GOAL,
                              Keys.PERCEIVED, Keys.SLOT, Keys.PLACE_GOAL)
"""The per-task keys a new task starts without (nothing of the previous object carries over)."""


class RobotBehaviour(py_trees.behaviour.Behaviour):
    """A leaf that talks to the robot.

    Args:
        name: Node name shown in the tree.
        config: The typed config (defaults when None).
    """

    def __init__(self, name: str, config: Config | None = None):
        super().__init__(name)
        self.config = config or Config()
        self.robot: "RobotInterface | None" = None
        self._mission = self.attach_blackboard_client(name=f"{name}/mission")
        self._mission.register_key(Keys.FAILURE, access=Access.WRITE)
        self._mission.register_key(Keys.FAILURE_MESSAGE, access=Access.WRITE)
        self._mission.register_key(Keys.EVENTS, access=Access.WRITE)

    # ---- lifecycle -----------------------------------------------------------------------
    def setup(self, **kwargs: typing.Any) -> None:
        """Takes ``robot`` (required to tick) and optionally ``config`` from the tree's setup."""
        robot = kwargs.get("robot")
        if robot is not None:
            self.robot = robot
        config = kwargs.get("config")
        if config is not None:
            self.config = config

    # ---- helpers -------------------------------------------------------------------------
    def bb(self, *keys: tuple[str, Access]) -> py_trees.blackboard.Client:
        """A blackboard client of this node with ``keys`` registered as ``(key, access)``."""
        client = self.attach_blackboard_client(name=f"{self.name}/{len(self.blackboards)}")
        for key, access in keys:
            client.register_key(key, access=access)
        return client

    @staticmethod
    def get(client: py_trees.blackboard.Client, key: str, default: typing.Any = None) -> typing.Any:
        """``client``'s value of ``key``, or ``default`` when the key was never written."""
        try:
            return client.get(key)
        except KeyError:
            return default

    def now(self) -> float:
        """The robot's clock (simulated time in simulation)."""
        return self.robot.now()

    def fail(self, failure: str, message: str) -> Status:
        """Records a named failure on the blackboard, reports it as an event, returns FAILURE."""
        self._mission.set(Keys.FAILURE, failure)
        self._mission.set(Keys.FAILURE_MESSAGE, f"{self.name}: {message}")
        self.feedback_message = f"failed ({failure}): {message}"
        self.logger.debug(f"{self.name}: {failure}: {message}")
        self.emit(f"{self.name}: {failure}: {message}")
        return Status.FAILURE

    def emit(self, text: str) -> None:
        """Queues a progress line for the runner's ``on_event``."""
        events = self.get(self._mission, Keys.EVENTS)
        if events is None:
            events = []
        events.append(text)
        self._mission.set(Keys.EVENTS, events)

    def require_robot(self) -> None:
        if self.robot is None:
            raise RuntimeError(
                f"behaviour {self.name!r} has no robot: call py_trees.trees.setup(root, robot=...) "
                "(MissionRunner does) before ticking")

    def initialise(self) -> None:
        self.require_robot()


class Wait(RobotBehaviour):
    """RUNNING for ``duration`` seconds of the robot's clock, then SUCCESS (stops the base)."""

    def __init__(self, name: str, duration: float, config: Config | None = None, stop_base: bool = True):
        super().__init__(name, config)
        self.duration = float(duration)
        self.stop_base = stop_base
        self._start = 0.0

    def initialise(self) -> None:
        super().initialise()
        self._start = self.now()
        if self.stop_base:
            self.robot.stop_base()

    def update(self) -> Status:
        left = self.duration - (self.now() - self._start)
        if left <= 0.0:
            self.feedback_message = "waited"
            return Status.SUCCESS
        self.feedback_message = f"waiting {left:.1f} s"
        return Status.RUNNING


class Fail(RobotBehaviour):
    """FAILURE at once with a named failure (ends a branch that has exhausted its options).

    With ``failure=None`` it fails without overwriting an earlier named failure (a recovery that
    gives the original reason back). With ``defer_to_earlier`` it names ``failure`` only when no
    failure is pending: a fallback after a failed task keeps the task's reason.
    """

    def __init__(self, name: str, failure: str | None = None, message: str = "",
                 config: Config | None = None, defer_to_earlier: bool = False):
        super().__init__(name, config)
        self.failure = failure
        self.message = message
        self.defer_to_earlier = defer_to_earlier

    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        pending = self.get(self._mission, Keys.FAILURE)
        if self.failure is None or (self.defer_to_earlier and pending):
            self.feedback_message = f"passing the failure on ({pending})"
            return Status.FAILURE
        return self.fail(self.failure, self.message)


class ClearTask(RobotBehaviour):
    """Sets every key of :data:`TASK_KEYS` to None; SUCCESS (the first step of every task)."""

    def __init__(self, name: str = "Start task", config: Config | None = None):
        super().__init__(name, config)
        self._task = self.bb(*((key, Access.WRITE) for key in TASK_KEYS))

    def initialise(self) -> None:
        pass

    def update(self) -> Status:
        for key in TASK_KEYS:
            self._task.set(key, None)
        # A new task starts with no pending failure: only its own can end the mission.
        self._mission.set(Keys.FAILURE, None)
        self._mission.set(Keys.FAILURE_MESSAGE, None)
        self.feedback_message = "task keys cleared"
        return Status.SUCCESS
