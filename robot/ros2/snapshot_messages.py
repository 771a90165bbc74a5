"""A py_trees tree as py_trees_ros snapshots: ``py_trees_ros_interfaces/msg/BehaviourTree`` (pure).

The message is the one ``py_trees_ros.trees.BehaviourTree`` publishes on its snapshot streams and
its tools (``py-trees-tree-watcher``, rqt_py_trees) read: every behaviour of the tree, parents
before children, each a ``Behaviour`` with

- ``own_id``, ``parent_id`` (zero-filled for the root), ``child_ids`` (in order) and ``tip_id``
  (zero-filled when the tip is the behaviour itself or it has none) and, for composites,
  ``current_child_id``: the behaviours' own ``id`` as 16 bytes. The mission runner gives every
  node a stable id (:func:`anticipate.trees.ids.assign_ids`, derived from the node's path) before
  the tree is set up, so the snapshots and the tick recording name a node by the same id;
- ``name``, ``class_name`` (``module.Class``), ``type`` (``SEQUENCE``, ``SELECTOR``, ``PARALLEL``,
  ``DECORATOR``, else ``BEHAVIOUR``), ``additional_detail`` (``WithMemory`` for a sequence or
  selector with memory; a parallel's policy without its ``Success`` prefix, with the indices of
  its selected children), ``blackbox_level``;
- ``status`` (``INVALID`` 1, ``RUNNING`` 2, ``SUCCESS`` 3, ``FAILURE`` 4), ``message`` (the
  behaviour's feedback message), ``is_active`` (it ran in the last tick) and
  ``blackboard_access`` (every key its blackboard clients registered: ``r``, ``w``, ``x``).

The tree message adds ``changed`` (the visited path or a status on it differs from the previous
tick's), ``blackboard_on_visited_path`` (every key a client of a behaviour that ran registered,
with ``str()`` of its value, ``-`` when unset), ``blackboard_activity`` (the activity stream's
items of the tick) and ``statistics`` (:class:`TickStatistics`).

:func:`parse_behaviour_tree` reads a message back into a :class:`TreeSnapshot` (structure,
statuses, blackboard), checking that it describes one tree.

No node, no DDS: rclpy is not imported; the node side is
:mod:`anticipate.robot.ros2.snapshot_stream`.
"""

from __future__ import annotations

import collections
import functools
import statistics
import uuid
from collections.abc import Collection, Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import py_trees
from diagnostic_msgs.msg import KeyValue as DiagnosticKeyValue
from py_trees.common import BlackBoxLevel, Status
from py_trees_ros_interfaces.msg import ActivityItem, Behaviour, BehaviourTree, KeyValue, Statistics
from unique_identifier_msgs.msg import UUID

from anticipate.robot.ros2.messages import MalformedMessage, sec_to_stamp

__all__ = [
    "STATUS_CONSTANTS",
    "STATISTICS_WINDOW",
    "uuid_to_msg",
    "msg_to_uuid",
    "behaviour_type",
    "additional_detail",
    "walk",
    "behaviour_fields",
    "behaviour_message",
    "behaviour_messages",
    "blackboard_on_visited_path",
    "activity_messages",
    "tree_message",
    "TickStatistics",
    "SnapshotNode",
    "TreeSnapshot",
    "parse_behaviour_tree",
]

#: py_trees' statuses as the message's constants.
STATUS_CONSTANTS: dict[Status, int] = {Status.INVALID: Behaviour.INVALID, Status.RUNNING: Behaviour.RUNNING,
                                       Status.SUCCESS: Behaviour.SUCCESS, Status.FAILURE: Behaviour.FAILURE}
_STATUSES = {value: status for status, value in STATUS_CONSTANTS.items()}
_BLACKBOX = {BlackBoxLevel.DETAIL: Behaviour.BLACKBOX_LEVEL_DETAIL,
             BlackBoxLevel.COMPONENT: Behaviour.BLACKBOX_LEVEL_COMPONENT,
             BlackBoxLevel.BIG_PICTURE: Behaviour.BLACKBOX_LEVEL_BIG_PICTURE}
_ACCESS = (("read", Behaviour.BLACKBOARD_ACCESS_READ), ("write", Behaviour.BLACKBOARD_ACCESS_WRITE),
           ("exclusive", Behaviour.BLACKBOARD_ACCESS_EXCLUSIVE_WRITE))
_ZERO = bytes(16)
STATISTICS_WINDOW = 10
"""Ticks over which :class:`TickStatistics` averages (as py_trees_ros)."""


def uuid_to_msg(value: uuid.UUID | None) -> UUID:
    """A behaviour's id as ``unique_identifier_msgs/UUID`` (None: the zero-filled UUID)."""
    return UUID(uuid=list(_ZERO if value is None else value.bytes))


@functools.lru_cache(maxsize=4096)
def _shared_uuid_msg(value: uuid.UUID | None) -> UUID:
    """:func:`uuid_to_msg`, one message per id shared by every snapshot (the ids of a tree do not
    change from tick to tick, and the messages are only read)."""
    return uuid_to_msg(value)


def msg_to_uuid(msg: UUID) -> uuid.UUID | None:
    """The id in ``msg`` exactly as it was sent (None for the zero-filled UUID)."""
    data = bytes(bytearray(msg.uuid))
    return None if data == _ZERO else uuid.UUID(bytes=data)


def behaviour_type(behaviour: py_trees.behaviour.Behaviour) -> int:
    """The behaviour's ``type`` constant (``Behaviour.SEQUENCE``, ... ``BEHAVIOUR``)."""
    if isinstance(behaviour, py_trees.composites.Sequence):
        return Behaviour.SEQUENCE
    if isinstance(behaviour, py_trees.composites.Selector):
        return Behaviour.SELECTOR
    if isinstance(behaviour, py_trees.composites.Parallel):
        return Behaviour.PARALLEL
    if isinstance(behaviour, py_trees.decorators.Decorator):
        return Behaviour.DECORATOR
    if isinstance(behaviour, py_trees.behaviour.Behaviour):
        return Behaviour.BEHAVIOUR
    return Behaviour.UNKNOWN_TYPE


def additional_detail(behaviour: py_trees.behaviour.Behaviour) -> str:
    """``WithMemory`` (a sequence or selector with memory), a parallel's policy (``OnAll``,
    ``OnOne``, ``OnSelected(0, 2)``: the selected children's indices), else ``""``."""
    if isinstance(behaviour, py_trees.composites.Parallel):
        policy = behaviour.policy
        text = type(policy).__name__.replace("Success", "")
        selected = getattr(policy, "children", None)
        if selected is not None:
            indices = sorted(behaviour.children.index(child) for child in selected
                             if child in behaviour.children)
            text += f"({', '.join(str(i) for i in indices)})"
        return text
    if isinstance(behaviour, (py_trees.composites.Sequence, py_trees.composites.Selector)) and behaviour.memory:
        return "WithMemory"
    return ""


def walk(root: py_trees.behaviour.Behaviour) -> Iterator[py_trees.behaviour.Behaviour]:
    """Every behaviour of the tree under ``root``, parents before children (each parent's
    children in order): the order of a snapshot's ``behaviours``."""
    stack = [root]
    while stack:
        node = stack.pop()
        yield node
        stack.extend(reversed(node.children))


def behaviour_fields(behaviour: py_trees.behaviour.Behaviour, active: bool) -> dict[str, Any]:
    """The fields of :func:`behaviour_message` as plain values (no message classes): the ids
    (``own_id``, ``parent_id``, ``tip_id``, ``current_child_id``, the items of ``child_ids``) as
    :class:`uuid.UUID`, None for the zero-filled UUID, and ``blackboard_access`` as ``(key,
    code)`` pairs; the others as the message has them. ``active``: it ran in the last tick.

    The fields that follow from the tree's structure (ids, class, type, detail, blackbox level,
    blackboard access) are kept per behaviour and computed again when its id, parent, children
    or number of registered keys change: a snapshot is taken after every tick."""
    tip = behaviour.tip()
    current = getattr(behaviour, "current_child", None)
    fields = dict(_structure_fields(behaviour))
    fields.update(name=behaviour.name, tip_id=None if tip is None or tip is behaviour else tip.id,
                  current_child_id=None if current is None else current.id,
                  status=STATUS_CONSTANTS.get(behaviour.status, 0), message=behaviour.feedback_message,
                  is_active=bool(active))
    return fields


_STRUCTURE: dict[int, tuple[tuple, dict[str, Any]]] = {}


def _structure_fields(behaviour: py_trees.behaviour.Behaviour) -> dict[str, Any]:
    clients = behaviour.blackboards
    signature = (behaviour.id, id(behaviour.parent), tuple(map(id, behaviour.children)),
                 sum(len(c.read) + len(c.write) + len(c.exclusive) for c in clients))
    found = _STRUCTURE.get(id(behaviour))
    if found is not None and found[0] == signature:
        return found[1]
    fields = {
        "class_name": f"{type(behaviour).__module__}.{type(behaviour).__name__}",
        "own_id": behaviour.id,
        "parent_id": None if behaviour.parent is None else behaviour.parent.id,
        "child_ids": [child.id for child in behaviour.children],
        "type": behaviour_type(behaviour),
        "additional_detail": additional_detail(behaviour),
        "blackbox_level": _BLACKBOX.get(behaviour.blackbox_level, Behaviour.BLACKBOX_LEVEL_NOT_A_BLACKBOX),
        "blackboard_access": [(key, code) for client in clients for attribute, code in _ACCESS
                              for key in sorted(getattr(client, attribute))],
    }
    if len(_STRUCTURE) > 20000:  # trees built and dropped (tests, reloads): stay small
        _STRUCTURE.clear()
    _STRUCTURE[id(behaviour)] = (signature, fields)
    return fields


def behaviour_message(behaviour: py_trees.behaviour.Behaviour, active: bool) -> Behaviour:
    """One behaviour as ``py_trees_ros_interfaces/msg/Behaviour`` (:func:`behaviour_fields`);
    ``active``: it ran in the last tick."""
    fields = behaviour_fields(behaviour, active)
    for name in ("own_id", "parent_id", "tip_id", "current_child_id"):
        fields[name] = _shared_uuid_msg(fields[name])
    fields["child_ids"] = [_shared_uuid_msg(child) for child in fields["child_ids"]]
    fields["blackboard_access"] = [KeyValue(key=key, value=code) for key, code in fields["blackboard_access"]]
    return Behaviour(**fields)


def behaviour_messages(root: py_trees.behaviour.Behaviour, visited: Collection[uuid.UUID]) -> list[Behaviour]:
    """Every behaviour of the tree under ``root`` (:func:`walk`); ``visited``: ids of the
    behaviours that ran in the last tick."""
    return [behaviour_message(node, node.id in visited) for node in walk(root)]


def blackboard_on_visited_path(client_ids: Collection[uuid.UUID]) -> list[DiagnosticKeyValue]:
    """Every key that one of the blackboard clients ``client_ids`` (those of the behaviours that
    ran) registered, by key, with ``str()`` of its value (``-`` when it is not set)."""
    out = []
    for key in sorted(py_trees.blackboard.Blackboard.keys_filtered_by_clients(set(client_ids))):
        try:
            value = str(py_trees.blackboard.Blackboard.get(key))
        except KeyError:
            value = "-"
        out.append(DiagnosticKeyValue(key=key, value=value))
    return out


def activity_messages(items: Iterable[py_trees.blackboard.ActivityItem]) -> list[ActivityItem]:
    """Blackboard activity stream items as ``ActivityItem`` messages (values as ``str()``)."""
    return [ActivityItem(key=item.key, client_name=item.client_name, activity_type=item.activity_type,
                         previous_value=str(item.previous_value), current_value=str(item.current_value))
            for item in items]


def tree_message(root: py_trees.behaviour.Behaviour, visited: Collection[uuid.UUID], changed: bool, *,
                 statistics: Statistics | None = None,
                 blackboard: list[DiagnosticKeyValue] | None = None,
                 activity: list[ActivityItem] | None = None,
                 behaviours: list[Behaviour] | None = None) -> BehaviourTree:
    """The snapshot of the tree under ``root``.

    Args:
        root: The tree's root.
        visited: Ids of the behaviours that ran in the last tick (``is_active``).
        changed: The tree's ``changed`` flag.
        statistics: The tick's statistics (:meth:`TickStatistics.finish`); None: zeros.
        blackboard: ``blackboard_on_visited_path`` (:func:`blackboard_on_visited_path`).
        activity: ``blackboard_activity`` (:func:`activity_messages`).
        behaviours: :func:`behaviour_messages` of this tick, when already converted (several
            streams share them); None converts them here.
    """
    if behaviours is None:
        behaviours = behaviour_messages(root, visited)
    return BehaviourTree(behaviours=behaviours, changed=bool(changed),
                         blackboard_on_visited_path=list(blackboard or ()),
                         blackboard_activity=list(activity or ()),
                         statistics=statistics if statistics is not None else Statistics())


class TickStatistics:
    """The ``statistics`` of a snapshot, as py_trees_ros computes them: the tick count (ticks
    before this one), the tick's start stamp, its duration and the interval since the previous
    tick's start, with their mean and sample variance over the last :data:`STATISTICS_WINDOW`
    ticks. Times in seconds of whatever clock the caller reads (the stream node: wall time, so a
    tick's duration is its computing time also on a simulated clock)."""

    def __init__(self) -> None:
        self._starts: collections.deque[float] = collections.deque(maxlen=STATISTICS_WINDOW)
        self._intervals: collections.deque[float] = collections.deque(maxlen=STATISTICS_WINDOW)
        self._durations: collections.deque[float] = collections.deque(maxlen=STATISTICS_WINDOW)
        self.current: Statistics | None = None
        """The statistics of the last tick started (None before the first)."""

    def start(self, count: int, now: float) -> None:
        """A tick starts at ``now``; ``count`` ticks ran before it."""
        self._intervals.append(now - self._starts[-1] if self._starts else 0.0)
        self._starts.append(now)
        mean = sum(self._intervals) / len(self._intervals)
        self.current = Statistics(count=int(count), stamp=sec_to_stamp(now),
                                  tick_interval=self._intervals[-1], tick_interval_average=mean,
                                  tick_interval_variance=_variance(self._intervals, mean))

    def finish(self, now: float) -> Statistics:
        """The tick started last ended at ``now``: its statistics, complete."""
        if self.current is None or not self._starts:
            raise RuntimeError("TickStatistics.finish before start")
        self._durations.append(now - self._starts[-1])
        mean = sum(self._durations) / len(self._durations)
        stats = self.current
        stats.tick_duration = self._durations[-1]
        stats.tick_duration_average = mean
        stats.tick_duration_variance = _variance(self._durations, mean)
        return stats


def _variance(values: collections.deque[float], mean: float) -> float:
    return statistics.variance(values, mean) if len(values) > 1 else 0.0


# ---- reading a snapshot back --------------------------------------------------------------
@dataclass
class SnapshotNode:
    """One behaviour of a :class:`TreeSnapshot`."""

    id: uuid.UUID
    name: str
    class_name: str
    type: int
    """``Behaviour.SEQUENCE``, ... ``BEHAVIOUR``."""
    status: Status
    message: str
    active: bool
    parent: uuid.UUID | None
    children: list[uuid.UUID]
    tip: uuid.UUID | None
    """The tip's id; the node's own id when the message says "itself or none"."""
    detail: str = ""
    blackbox_level: int = Behaviour.BLACKBOX_LEVEL_NOT_A_BLACKBOX
    access: dict[str, str] = field(default_factory=dict)
    """Blackboard key -> ``r``, ``w`` or ``x`` (the last registration of a key wins)."""


@dataclass
class TreeSnapshot:
    """A ``BehaviourTree`` message read back: the tree's structure and statuses."""

    root: uuid.UUID
    nodes: dict[uuid.UUID, SnapshotNode]
    """By id, parents before children (the message's order)."""
    changed: bool
    count: int
    """``statistics.count``: the ticks before the one this snapshot shows."""
    blackboard: dict[str, str]
    """``blackboard_on_visited_path``."""

    def children(self, node_id: uuid.UUID) -> list[SnapshotNode]:
        """The children of ``node_id`` in order."""
        return [self.nodes[child] for child in self.nodes[node_id].children]


def parse_behaviour_tree(msg: BehaviourTree) -> TreeSnapshot:
    """The tree a snapshot describes.

    Raises:
        MalformedMessage: No behaviours, not exactly one root, an id twice, a child or parent
            id that is not in the message, a child id twice, a child whose ``parent_id`` is not
            the behaviour that lists it (or a parent that does not list it), behaviours not under
            the root (a cycle of parents), an unknown status.
    """
    nodes: dict[uuid.UUID, SnapshotNode] = {}
    for i, b in enumerate(msg.behaviours):
        own = msg_to_uuid(b.own_id)
        if own is None:
            raise MalformedMessage(f"behaviours[{i}] ({b.name!r}): zero own_id")
        if own in nodes:
            raise MalformedMessage(f"behaviours[{i}] ({b.name!r}): id {own} twice")
        if b.status not in _STATUSES:
            raise MalformedMessage(f"behaviours[{i}] ({b.name!r}): unknown status {b.status}")
        children = [msg_to_uuid(c) for c in b.child_ids]
        if None in children:
            raise MalformedMessage(f"behaviours[{i}] ({b.name!r}): a zero child id")
        if len(set(children)) != len(children):
            raise MalformedMessage(f"behaviours[{i}] ({b.name!r}): a child id twice")
        tip = msg_to_uuid(b.tip_id)
        nodes[own] = SnapshotNode(own, b.name, b.class_name, int(b.type), _STATUSES[b.status], b.message,
                                  bool(b.is_active), msg_to_uuid(b.parent_id),
                                  [c for c in children if c is not None], own if tip is None else tip,
                                  b.additional_detail, int(b.blackbox_level),
                                  {kv.key: kv.value for kv in b.blackboard_access})
    roots = [n.id for n in nodes.values() if n.parent is None]
    if len(roots) != 1:
        raise MalformedMessage(f"behaviours: {len(roots)} roots (behaviours without a parent), expected 1")
    for node in nodes.values():
        for child in node.children:
            if child not in nodes:
                raise MalformedMessage(f"{node.name!r}: child {child} is not in the message")
            if nodes[child].parent != node.id:
                raise MalformedMessage(f"{nodes[child].name!r}: listed as a child of {node.name!r}, "
                                       "parent_id says otherwise")
        if node.parent is not None and (node.parent not in nodes or node.id not in nodes[node.parent].children):
            raise MalformedMessage(f"{node.name!r}: parent {node.parent} does not list it")
        if node.tip not in nodes:
            raise MalformedMessage(f"{node.name!r}: tip {node.tip} is not in the message")
    reached, stack = {roots[0]}, [roots[0]]
    while stack:
        for child in nodes[stack.pop()].children:
            if child not in reached:
                reached.add(child)
                stack.append(child)
    if len(reached) != len(nodes):
        raise MalformedMessage(f"behaviours: {len(nodes) - len(reached)} not under the root "
                               "(their parents form a cycle)")
    return TreeSnapshot(roots[0], nodes, bool(msg.changed), int(msg.statistics.count),
                        {kv.key: kv.value for kv in msg.blackboard_on_visited_path})
