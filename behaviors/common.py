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

from typing import Any

import py_trees
from py_trees.common import Access, Status

from anticipate.behaviors.ports import Port, ports
from anticipate.config import Config
from anticipate.robot.interface import RobotInterface

__all__ = ["Keys", "TASK_KEYS", "RobotBehaviour", "Wait", "Fail", "ClearTask", "Status"]


class Keys:
    """Blackboard keys shared by leaves, trees and the runner (absolute names).

    ``/mission/*`` keys live for the whole mission; ``/task/*`` keys belong to the object being
    handled and are cleared by :class:`ClearTask` at the start of every task. Each key's
    docstring gives its type and who writes it (the runner's ``blackboard_init`` is
    :func:`anticipate.trees.mission.mission_blackboard`).
    """

    FAILURE = "/mission/failure"
    """``str | None``: stable name of the last named failure, e.g. ``no_progress``,
    ``co_carrier_released``. Written by :meth:`RobotBehaviour.fail` (every leaf),
    :class:`~anticipate.behaviors.safety.SafetyGuard` (``stale_state``); cleared by
    :class:`ClearTask` and :class:`~anticipate.behaviors.layout.UpdateLayout`."""
    FAILURE_MESSAGE = "/mission/failure_message"
    """``str | None``: a sentence for the user about that failure; written with :attr:`FAILURE`."""
    EVENTS = "/mission/events"
    """``list[str]``: progress lines, appended by :meth:`RobotBehaviour.emit`; the runner drains
    them after every tick and hands them to ``on_event``."""
    LAYOUT = "/mission/layout"
    """:class:`anticipate.scene.Layout`: the target layout L still to fill. Set by the mission's
    blackboard init; :class:`~anticipate.behaviors.layout.UpdateLayout` removes filled slots."""
    TABLE_AREA = "/mission/table_pickup_area"
    """:class:`anticipate.scene.Area` ``A_pick^table`` (or None). Set by the blackboard init."""
    CHAIR_AREA = "/mission/chair_pickup_area"
    """:class:`anticipate.scene.Area` ``A_pick^chair`` (or None). Set by the blackboard init."""
    PLACEMENTS = "/mission/placements"
    """``list[dict]``: placements so far, each ``{id, object, class, trans_error_m,
    yaw_error_deg, time, estimate, checked_by, warnings}``; appended by
    :class:`~anticipate.behaviors.layout.UpdateLayout`."""
    DROPPED = "/mission/dropped"
    """``dict[str, ndarray (3,)] | None``: tables a task set down before their slot (the person
    let go mid-carry, or the placement check found it off its slot), by id, with the pose they
    were last known at; the next table task fetches such a table again from where it stands.
    Written by :class:`~anticipate.behaviors.carry.ReportCarryFailure` and
    :class:`~anticipate.behaviors.placement.VerifyPlacement`; an id is removed when its object is
    placed (:class:`~anticipate.behaviors.layout.UpdateLayout`)."""
    OBJECT_ID = "/task/object_id"
    """``str``: id of the object the current task handles. Written by
    :class:`~anticipate.behaviors.anticipation.AnticipatePickupPose`,
    :class:`~anticipate.behaviors.anticipation.TouchscreenInput` (tables) and
    :class:`~anticipate.behaviors.chair.SelectChair` (chairs)."""
    SIDE = "/task/side"
    """``int``: side of the table the robot grasps, +1 along the table's x-axis, -1 opposite.
    Written by ``AnticipatePickupPose`` and ``TouchscreenInput``."""
    PERSON_ID = "/task/person_id"
    """``int | None``: track id of the person the current task works with. Written by
    :class:`~anticipate.behaviors.person.WaitForPerson`, ``AnticipatePickupPose`` and
    ``TouchscreenInput`` (None: the baseline follows no track)."""
    PICKUP_GOAL = "/task/pickup_goal"
    """``ndarray (3,)``: robot pose ``(x, y, theta)`` in ``map`` to pick the object up from.
    Written by ``AnticipatePickupPose``, ``TouchscreenInput``, ``SelectChair`` and
    :class:`~anticipate.behaviors.chair_release.VerifyChairOnSlot` (the re-grasp pose)."""
    PERCEIVED = "/task/perceived"
    """:class:`anticipate.behaviors.perception.PerceivedObject`: the onboard perception of the
    object. Written by :class:`~anticipate.behaviors.perception.AlignAndPerceive`; cleared by
    ``SelectChair`` and ``VerifyChairOnSlot``."""
    SLOT = "/task/slot"
    """:class:`anticipate.scene.Slot`: the layout slot the current object goes to. Written by
    ``SelectChair`` and :class:`~anticipate.behaviors.carry.CarryCompliant`; cleared by
    ``UpdateLayout``."""
    PLACE_GOAL = "/task/place_goal"
    """``ndarray (3,)``: robot pose in ``map`` that puts the object on the slot. Written by
    ``CarryCompliant`` and :class:`~anticipate.behaviors.chair.PushChairToSlot`."""
    PLACED_POSE = "/task/placed_pose"
    """``ndarray (3,) | None``: where the check after the release saw the object, in ``map``;
    written by :class:`~anticipate.behaviors.placement.VerifyPlacement` and
    :class:`~anticipate.behaviors.chair_release.VerifyChairOnSlot`, recorded by ``UpdateLayout``."""
    PLACED_BY = "/task/placed_by"
    """``str | None``: what saw the object there: ``sensor network`` or ``head camera``; written
    with :attr:`PLACED_POSE`."""
    WARNINGS = "/task/warnings"
    """``list[str] | None``: trouble the task got past without failing (a gripper whose open
    timed out with nothing held); appended by
    :class:`~anticipate.behaviors.manipulation.SetGrippers`, recorded with the placement by
    ``UpdateLayout``."""
    NAV_GOAL = "/task/nav_goal"
    """``ndarray (3,)``: goal of a generic navigation subtree; set by the blackboard init of
    whoever runs that tree (the navigation experiment)."""


TASK_KEYS: tuple[str, ...] = (Keys.OBJECT_ID, Keys.SIDE, Keys.PERSON_ID, Keys.PICKUP_GOAL,
                              Keys.PERCEIVED, Keys.SLOT, Keys.PLACE_GOAL, Keys.PLACED_POSE,
                              Keys.PLACED_BY, Keys.WARNINGS)
"""The per-task keys a new task starts without (nothing of the previous object carries over)."""


class RobotBehaviour(py_trees.behaviour.Behaviour):
    """A leaf that talks to the robot.

    Every leaf writes ``/mission/failure``, ``/mission/failure_message`` (through :meth:`fail`)
    and appends to ``/mission/events`` (through :meth:`emit`).

    Args:
        name: Node name shown in the tree.
        config: The typed config (defaults when None).
    """

    def __init__(self, name: str, config: Config | None = None) -> None:
        super().__init__(name)
        self.config = config or Config()
        self._robot: RobotInterface | None = None
        self._mission = self.attach_blackboard_client(name=f"{name}/mission")
        self._mission.register_key(Keys.FAILURE, access=Access.WRITE)
        self._mission.register_key(Keys.FAILURE_MESSAGE, access=Access.WRITE)
        self._mission.register_key(Keys.EVENTS, access=Access.WRITE)

    # ---- the robot -------------------------------------------------------------------------
    @property
    def robot(self) -> RobotInterface:
        """The robot the tree's setup handed over (RuntimeError before: see :meth:`require_robot`)."""
        return self.require_robot()

    @robot.setter
    def robot(self, robot: RobotInterface) -> None:
        self._robot = robot

    @property
    def has_robot(self) -> bool:
        """Whether the tree's setup handed a robot over (``terminate`` may run before it did)."""
        return self._robot is not None

    # ---- lifecycle -----------------------------------------------------------------------
    def setup(self, **kwargs: Any) -> None:
        """Takes ``robot`` (required to tick) and optionally ``config`` from the tree's setup."""
        robot = kwargs.get("robot")
        if robot is not None:
            self._robot = robot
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
    def get(client: py_trees.blackboard.Client, key: str, default: Any = None) -> Any:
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

    def require_robot(self) -> RobotInterface:
        """The robot; RuntimeError when the tree's setup handed none over."""
        if self._robot is None:
            raise RuntimeError(
                f"behaviour {self.name!r} has no robot: call py_trees.trees.setup(root, robot=...) "
                "(MissionRunner does) before ticking")
        return self._robot

    def initialise(self) -> None:
        self.require_robot()


@ports(Port("duration", float, unit="s"), Port("stop_base", bool))
class Wait(RobotBehaviour):
    """Waits ``duration`` seconds of the robot's clock.

    Robot: ``stop_base`` in ``initialise`` (with ``stop_base``).

    Status:
        * RUNNING: until ``duration`` has passed since ``initialise``.
        * SUCCESS: then.

    Args:
        name: Node name.
        duration: How long to wait, s.
        config: Config.
        stop_base: Stop the base when the wait starts.
    """

    def __init__(self, name: str, duration: float, config: Config | None = None,
                 stop_base: bool = True) -> None:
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


@ports(Port("failure", str), Port("message", str), Port("defer_to_earlier", bool))
class Fail(RobotBehaviour):
    """Fails at once with a named failure (ends a branch that has exhausted its options).

    With ``failure=None`` it fails without overwriting an earlier named failure (a recovery that
    gives the original reason back). With ``defer_to_earlier`` it names ``failure`` only when no
    failure is pending: a fallback after a failed task keeps the task's reason.

    Blackboard: reads ``/mission/failure`` (the pending failure); writes it and
    ``/mission/failure_message`` unless it passes the pending one on.

    Status:
        * FAILURE: always, with ``failure`` (or the pending failure passed on).

    Args:
        name: Node name.
        failure: The failure's stable name, or None to pass the pending one on.
        message: The sentence for the user.
        config: Config.
        defer_to_earlier: Keep a pending failure instead of naming ``failure``.
    """

    def __init__(self, name: str, failure: str | None = None, message: str = "",
                 config: Config | None = None, defer_to_earlier: bool = False) -> None:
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


@ports()
class ClearTask(RobotBehaviour):
    """The first step of every task: nothing of the previous object carries over.

    Blackboard: writes None to every key of :data:`TASK_KEYS`, ``/mission/failure`` and
    ``/mission/failure_message`` (only the new task's own failure can end the mission).

    Status:
        * SUCCESS: at once.
    """

    def __init__(self, name: str = "Start task", config: Config | None = None) -> None:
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
