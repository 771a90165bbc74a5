"""A ticking tree's snapshot streams and their services, as ``py_trees_ros.trees.BehaviourTree``
serves them, so py_trees_ros's tools (``py-trees-tree-watcher``, rqt_py_trees) can watch it.

:class:`SnapshotStreams` hooks onto a py_trees tree (any ``py_trees.trees.BehaviourTree``: the
mission runner's) and a node. After every tick each open stream is offered the tick's snapshot
(:mod:`anticipate.robot.ros2.snapshot_messages`) and publishes it when the tree changed (the
visited path or a status on it differs from the previous tick's), when its ``snapshot_period``
has passed since its last snapshot (0: every tick; ``inf``: only changes), and always the first
time. A change of the tree's graph (``insert_subtree``, ``prune_subtree``, ``replace_subtree``)
publishes at once on every stream (``changed`` true); nothing else is published between ticks.

Topics (``py_trees_ros_interfaces/msg/BehaviourTree``, out, reliable, transient local, keep last
1 — a late subscriber gets the last snapshot):

- ``~/snapshots``: the default stream, on unless the node parameter ``default_snapshot_stream``
  is false (py_trees_ros leaves it off by default; here it is what tools and loggers subscribe to).
  Its parameters are the node parameters ``default_snapshot_period`` (default 2.0 s),
  ``default_snapshot_blackboard_data`` (true) and ``default_snapshot_blackboard_activity``
  (false), which can be set while the tree runs (``ros2 param set``).
- ``~/snapshot_streams/_snapshots_<n>``, or the name asked for: the streams opened through the
  services.

Services (in, default service QoS):

- ``~/snapshot_streams/open`` (``py_trees_ros_interfaces/srv/OpenSnapshotStream``): opens a
  stream with the request's parameters (``blackboard_data``: the keys of the behaviours that ran,
  ``blackboard_activity``: the tick's blackboard activity, ``snapshot_period``) and answers its
  topic: none asked -> ``~/snapshot_streams/_snapshots_<n>``; a relative name -> under
  ``~/snapshot_streams/``; ``~/...`` or an absolute name as given. Opening a stream that is open
  reconfigures it.
- ``~/snapshot_streams/close`` (``CloseSnapshotStream``): closes the stream of ``topic_name``;
  ``result`` false when no such stream is open.
- ``~/snapshot_streams/reconfigure`` (``ReconfigureSnapshotStream``): new parameters for an open
  stream; ``result`` false when no such stream is open.

Blackboard activity is recorded only while a stream asks for it: the activity stream is enabled
then (and disabled again afterwards, unless someone else, e.g. the mission runner's tick
recording, had enabled it), and each snapshot carries the activity of its own tick.
"""

from __future__ import annotations

import itertools
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass

import py_trees
from py_trees_ros_interfaces.msg import BehaviourTree, SnapshotStreamParameters, Statistics
from py_trees_ros_interfaces.srv import CloseSnapshotStream, OpenSnapshotStream, ReconfigureSnapshotStream
from rcl_interfaces.msg import FloatingPointRange, ParameterDescriptor, SetParametersResult
from rclpy.expand_topic_name import expand_topic_name
from rclpy.node import Node
from rclpy.parameter import Parameter

from anticipate.robot.ros2 import qos
from anticipate.robot.ros2.messages import sec_to_stamp
from anticipate.robot.ros2.snapshot_messages import (
    TickStatistics,
    activity_messages,
    behaviour_messages,
    blackboard_on_visited_path,
    tree_message,
)

__all__ = ["StreamParameters", "SnapshotStreams", "DEFAULT_TOPIC", "DEFAULT_PERIOD"]

DEFAULT_TOPIC = "~/snapshots"
"""The default stream's topic (relative to the node)."""
DEFAULT_PERIOD = 2.0
"""The default stream's ``snapshot_period``, s (py_trees_ros's default)."""
_CLOSE_ENOUGH = 0.98  # a period "has passed" a little early: ticks are not exactly periodic
_DEFAULT_PARAMETERS = ("default_snapshot_stream", "default_snapshot_period", "default_snapshot_blackboard_data",
                       "default_snapshot_blackboard_activity")
_counter = itertools.count()  # the names of streams opened without one, unique in the process


@dataclass
class StreamParameters:
    """What a snapshot stream carries and how often (``SnapshotStreamParameters``)."""

    blackboard_data: bool = False
    """The keys the behaviours that ran registered, with their values."""
    blackboard_activity: bool = False
    """The blackboard activity of the tick."""
    snapshot_period: float = math.inf
    """Longest time between two snapshots, s: 0 every tick, ``inf`` only when the tree changed."""

    @classmethod
    def from_msg(cls, msg: SnapshotStreamParameters) -> StreamParameters:
        """The parameters of a service request."""
        return cls(bool(msg.blackboard_data), bool(msg.blackboard_activity), float(msg.snapshot_period))


class _Stream:
    def __init__(self, node: Node, topic: str, parameters: StreamParameters) -> None:
        self.topic = topic
        self.parameters = parameters
        self.publisher = node.create_publisher(BehaviourTree, topic, qos.latched())
        self.last: float | None = None  # monotonic time of the last snapshot

    def due(self, changed: bool, now: float) -> bool:
        return (self.last is None or changed
                or now - self.last >= _CLOSE_ENOUGH * self.parameters.snapshot_period)


class SnapshotStreams:
    """The snapshot streams of ``tree`` on ``node``, with their services and parameters.

    Args:
        node: The node that publishes and serves (e.g. the ROS 2 backend's).
        tree: The ticking tree. Its :class:`py_trees.visitors.SnapshotVisitor` is used (one is
            added when it has none); tick handlers and a tree-update handler are added to it.
        default_stream: Initial value of the node parameter ``default_snapshot_stream``.
        clock: Wall clock for the statistics, s (py_trees_ros stamps them with the system clock,
            so a tick's duration is its computing time also when the node follows ``/clock``).
    """

    def __init__(self, node: Node, tree: py_trees.trees.BehaviourTree, *, default_stream: bool = True,
                 clock: Callable[[], float] = time.time) -> None:
        self.node = node
        self.tree = tree
        self._clock = clock
        self._lock = threading.RLock()
        self._streams: dict[str, _Stream] = {}
        self._statistics = TickStatistics()
        self._owns_activity = False
        self._shut_down = False
        visitor = next((v for v in tree.visitors if isinstance(v, py_trees.visitors.SnapshotVisitor)), None)
        if visitor is None:
            visitor = py_trees.visitors.SnapshotVisitor()
            tree.add_visitor(visitor)
        self.visitor: py_trees.visitors.SnapshotVisitor = visitor
        self.default_topic = self.expand(DEFAULT_TOPIC)
        """The default stream's full topic name."""
        self._declare_parameters(default_stream)
        if node.get_parameter("default_snapshot_stream").value:
            self._open_default()
        node.add_on_set_parameters_callback(self._set_parameters)
        self._services = [
            node.create_service(OpenSnapshotStream, "~/snapshot_streams/open", self._open_service),
            node.create_service(CloseSnapshotStream, "~/snapshot_streams/close", self._close_service),
            node.create_service(ReconfigureSnapshotStream, "~/snapshot_streams/reconfigure",
                                self._reconfigure_service),
        ]
        self._activity: list[py_trees.blackboard.ActivityItem] | None = None
        self._last_statistics: Statistics | None = None
        tree.add_pre_tick_handler(self._pre_tick)
        # before every other post-tick handler: the tick's duration is the tick's own, and the
        # mission runner's tick recording clears the activity stream after it has read it
        tree.post_tick_handlers.insert(0, self._tick_done)
        tree.add_post_tick_handler(self._post_tick)
        self._chained_update = tree.tree_update_handler
        tree.tree_update_handler = self._tree_updated

    # ---- streams ------------------------------------------------------------------------
    def expand(self, topic_name: str | None) -> str:
        """A stream's full topic name from a request's ``topic_name`` (see the module)."""
        if not topic_name:
            topic_name = f"~/snapshot_streams/_snapshots_{next(_counter)}"
        elif not topic_name.startswith(("~", "/")):
            topic_name = f"~/snapshot_streams/{topic_name}"
        return expand_topic_name(topic_name, self.node.get_name(), self.node.get_namespace())

    @property
    def topics(self) -> dict[str, StreamParameters]:
        """The open streams: topic -> parameters."""
        with self._lock:
            return {topic: stream.parameters for topic, stream in self._streams.items()}

    def open(self, topic_name: str | None, parameters: StreamParameters) -> str:
        """Opens a stream (or reconfigures the one open on that topic); returns its topic."""
        topic = self.expand(topic_name)
        with self._lock:
            if topic in self._streams:
                self._streams[topic].parameters = parameters
            else:
                self._streams[topic] = _Stream(self.node, topic, parameters)
        return topic

    def close(self, topic_name: str) -> bool:
        """Closes the stream on ``topic_name``; False when none is open there."""
        with self._lock:
            stream = self._streams.pop(self.expand(topic_name) if topic_name else "", None)
        if stream is None:
            return False
        self.node.destroy_publisher(stream.publisher)
        return True

    def reconfigure(self, topic_name: str, parameters: StreamParameters) -> bool:
        """New parameters for the stream on ``topic_name``; False when none is open there."""
        with self._lock:
            stream = self._streams.get(self.expand(topic_name) if topic_name else "")
            if stream is None:
                return False
            stream.parameters = parameters
        return True

    def shutdown(self) -> None:
        """Closes every stream and service, takes the handlers off the tree and undeclares the
        node parameters (another tree's streams can then be made on the node)."""
        if self._shut_down:
            return
        self._shut_down = True
        tree = self.tree
        if self._pre_tick in tree.pre_tick_handlers:
            tree.pre_tick_handlers.remove(self._pre_tick)
        for handler in (self._tick_done, self._post_tick):
            if handler in tree.post_tick_handlers:
                tree.post_tick_handlers.remove(handler)
        if tree.tree_update_handler == self._tree_updated:
            tree.tree_update_handler = self._chained_update
        self.node.remove_on_set_parameters_callback(self._set_parameters)
        for service in self._services:
            self.node.destroy_service(service)
        self._services = []
        for topic in list(self.topics):
            self.close(topic)
        for name in _DEFAULT_PARAMETERS:
            if self.node.has_parameter(name):
                self.node.undeclare_parameter(name)
        self._sync_activity()

    # ---- ticks ---------------------------------------------------------------------------
    def _pre_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        self._sync_activity()
        stream = py_trees.blackboard.Blackboard.activity_stream
        if stream is not None and self._wants_activity():
            stream.clear()  # what a snapshot carries is its own tick's activity
        self._statistics.start(tree.count, self._clock())

    def _tick_done(self, tree: py_trees.trees.BehaviourTree) -> None:
        self._last_statistics = self._statistics.finish(self._clock())
        stream = py_trees.blackboard.Blackboard.activity_stream
        self._activity = list(stream.data) if stream is not None and self._wants_activity() else None

    def _post_tick(self, tree: py_trees.trees.BehaviourTree) -> None:
        if tree.root.tip() is None:
            self.node.get_logger().error(
                "no snapshot: the root has no tip (the tree is INVALID: a behaviour returned no status)",
                throttle_duration_sec=10.0)
            return
        if self._last_statistics is not None:
            self._publish(self.visitor.changed, self._last_statistics)

    def _tree_updated(self) -> None:
        if self._chained_update is not None:
            self._chained_update()
        statistics = self._last_statistics
        if statistics is not None:  # the tree has ticked: its snapshots are worth updating
            statistics.stamp = sec_to_stamp(self._clock())
            self._publish(True, statistics)

    def _publish(self, changed: bool, statistics: Statistics) -> None:
        now = time.monotonic()
        root = self.tree.root
        visited = self.visitor.visited
        with self._lock:
            due = [stream for stream in self._streams.values() if stream.due(changed, now)]
            if not due:
                return
            behaviours = behaviour_messages(root, visited)
            blackboard = (blackboard_on_visited_path(self.visitor.visited_blackboard_client_ids)
                          if any(s.parameters.blackboard_data for s in due) else None)
            activity = (activity_messages(self._activity)
                        if self._activity is not None and any(s.parameters.blackboard_activity for s in due)
                        else None)
            for stream in due:
                p = stream.parameters
                stream.publisher.publish(tree_message(
                    root, visited, changed or stream.last is None, statistics=statistics,
                    blackboard=blackboard if p.blackboard_data else None,
                    activity=activity if p.blackboard_activity else None, behaviours=behaviours))
                stream.last = now

    def _wants_activity(self) -> bool:
        with self._lock:
            return any(stream.parameters.blackboard_activity for stream in self._streams.values())

    def _sync_activity(self) -> None:
        """Enables the blackboard's activity stream while a stream wants it; disables it when
        none does any more, if it was enabled here."""
        bb = py_trees.blackboard.Blackboard
        if self._wants_activity():
            if bb.activity_stream is None:
                bb.enable_activity_stream()
                self._owns_activity = True
        elif self._owns_activity:
            if bb.activity_stream is not None:
                bb.disable_activity_stream()
            self._owns_activity = False

    # ---- services and parameters ---------------------------------------------------------
    def _open_service(self, request: OpenSnapshotStream.Request,
                      response: OpenSnapshotStream.Response) -> OpenSnapshotStream.Response:
        response.topic_name = self.open(request.topic_name, StreamParameters.from_msg(request.parameters))
        return response

    def _close_service(self, request: CloseSnapshotStream.Request,
                       response: CloseSnapshotStream.Response) -> CloseSnapshotStream.Response:
        response.result = self.close(request.topic_name)
        return response

    def _reconfigure_service(self, request: ReconfigureSnapshotStream.Request,
                             response: ReconfigureSnapshotStream.Response) -> ReconfigureSnapshotStream.Response:
        response.result = self.reconfigure(request.topic_name, StreamParameters.from_msg(request.parameters))
        return response

    def _declare_parameters(self, default_stream: bool) -> None:
        node = self.node
        node.declare_parameter("default_snapshot_stream", default_stream, ParameterDescriptor(
            description="enable/disable the default snapshot stream in ~/snapshots"))
        node.declare_parameter("default_snapshot_period", DEFAULT_PERIOD, ParameterDescriptor(
            description="time between snapshots, set to math.inf to only publish tree state changes",
            floating_point_range=[FloatingPointRange(from_value=0.0, to_value=math.inf)]))
        node.declare_parameter("default_snapshot_blackboard_data", True, ParameterDescriptor(
            description="append the blackboard variables on the visited path to the default snapshot stream"))
        node.declare_parameter("default_snapshot_blackboard_activity", False, ParameterDescriptor(
            description="append the blackboard activity stream to the default snapshot stream"))

    def _default_parameters(self, changes: dict[str, Parameter]) -> StreamParameters:
        def value(name: str) -> object:
            return (changes[name] if name in changes else self.node.get_parameter(name)).value

        period = value("default_snapshot_period")
        return StreamParameters(bool(value("default_snapshot_blackboard_data")),
                                bool(value("default_snapshot_blackboard_activity")),
                                float(period) if isinstance(period, (int, float)) else DEFAULT_PERIOD)

    def _open_default(self, changes: dict[str, Parameter] | None = None) -> None:
        self.open(self.default_topic, self._default_parameters(changes or {}))

    def _set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """The default stream follows its node parameters (called before they are stored)."""
        changes = {p.name: p for p in parameters if p.name in _DEFAULT_PARAMETERS}
        if changes:
            enabled = changes.pop("default_snapshot_stream", None)
            if (self.default_topic in self.topics) if enabled is None else bool(enabled.value):
                self._open_default(changes)
            else:
                self.close(self.default_topic)
        return SetParametersResult(successful=True)

