"""The sensor network on ROS 2: publishes the scene model M at fixed rates.

``SensorNetworkNode(source)`` calls ``source()`` for the newest :class:`SceneModel` and publishes,
each on its own timer (rates from ``config.perception`` unless given):

- persons as a ``PointCloud2`` (``topics.persons``, ``perception.person_rate``),
- objects as a ``PoseArray`` + JSON ``String`` sidecar (``topics.objects`` /
  ``topics.objects_meta``, ``perception.object_rate``),
- the robot pose estimate as ``PoseWithCovarianceStamped`` (``topics.robot_estimate``, by default
  ``/initialpose``, ``perception.robot_rate``),
- RViz markers (``topics.markers``), the anticipated goal (``topics.anticipated_goal``,
  when ``goal_source`` gives one) and, when ``virtual_cloud_source`` is given, Alg. 1's cloud.

It runs alone (its own context and executor, :meth:`spin`) or inside a bridge's context (pass
``context=``, then add :attr:`node` to the bridge's executor). Errors in a source are logged and
the publication skipped; the node never dies of bad data.
"""

from __future__ import annotations

import math
import time
from typing import Callable, Sequence

import numpy as np

import anticipate.robot.ros2  # noqa: F401  (DDS environment defaults)
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from rclpy.context import Context
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from anticipate.config import Config
from anticipate.robot.ros2.node_base import HostedNode
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.scene_codec import (encode_goal, encode_objects, encode_persons,
                                               encode_robot_estimate, encode_virtual_cloud,
                                               scene_markers)
from anticipate.scene import Layout, SceneModel

__all__ = ["SensorNetworkNode"]


class SensorNetworkNode(HostedNode):
    """Publishes a scene model source over ROS 2.

    Args:
        source: Returns the newest scene model (called on every timer).
        config: Rates (``perception.*_rate``, ``alg1.publish_rate``).
        ros: Topics and frames.
        node_name: Name of the node.
        context: An initialised rclpy context to live in (None: create and own one).
        domain_id: Domain id of an owned context.
        layout_source: Returns the layout whose slots are drawn as markers (optional).
        goal_source: Returns the anticipated goal ``(x, y, theta)`` in ``map`` or None (optional).
        virtual_cloud_source: Returns ``(points (N, 3) in base_link, stamp)`` (optional).
        marker_rate: Rate of markers and the anticipated goal, Hz.
        use_model_stamps: Stamp messages with the model's stamps (a simulator's clock) instead of
            the node clock.
    """

    def __init__(self, source: Callable[[], SceneModel], config: Config | None = None,
                 ros: Ros2Config | None = None, *, node_name: str = "anticipate_sensor_network",
                 context: Context | None = None, domain_id: int | None = None,
                 layout_source: Callable[[], Layout | None] | None = None,
                 goal_source: Callable[[], Sequence[float] | None] | None = None,
                 virtual_cloud_source: Callable[[], tuple[np.ndarray, float]] | None = None,
                 person_rate: float | None = None, object_rate: float | None = None,
                 robot_rate: float | None = None, marker_rate: float = 5.0,
                 use_model_stamps: bool = False) -> None:
        self.config = config or Config()
        self.ros = ros or Ros2Config()
        self.source = source
        self.layout_source = layout_source
        self.goal_source = goal_source
        self.virtual_cloud_source = virtual_cloud_source
        self.use_model_stamps = use_model_stamps
        self.published: dict[str, int] = {}
        """Messages published, by topic."""
        self._last_warn: dict[str, float] = {}
        super().__init__(node_name, context, domain_id)

        t, p = self.ros.topics, self.config.perception
        qos = QoSProfile(depth=self.ros.qos.depth, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE)
        node = self.node
        self._persons_pub = node.create_publisher(PointCloud2, t.persons, qos)
        self._objects_pub = node.create_publisher(PoseArray, t.objects, qos)
        self._meta_pub = node.create_publisher(String, t.objects_meta, qos)
        self._robot_pub = node.create_publisher(PoseWithCovarianceStamped, t.robot_estimate, qos)
        self._markers_pub = node.create_publisher(MarkerArray, t.markers, qos)
        self._goal_pub = node.create_publisher(PoseStamped, t.anticipated_goal, qos)
        self._cloud_pub = node.create_publisher(PointCloud2, t.virtual_cloud, qos)
        for rate, fn in ((person_rate or p.person_rate, self.publish_persons),
                         (object_rate or p.object_rate, self.publish_objects),
                         (robot_rate or p.robot_rate, self.publish_robot),
                         (marker_rate, self.publish_markers)):
            if rate > 0:
                node.create_timer(1.0 / rate, self._guard(fn))
        if virtual_cloud_source is not None and self.config.alg1.publish_rate > 0:
            node.create_timer(1.0 / self.config.alg1.publish_rate,
                              self._guard(self.publish_virtual_cloud))

    # ---- helpers ------------------------------------------------------------------------
    def now(self) -> float:
        return self.node.get_clock().now().nanoseconds * 1e-9

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_warn.get(key, -math.inf) >= 2.0:
            self._last_warn[key] = now
            self.node.get_logger().warning(text)

    def _guard(self, fn: Callable[[], None]) -> Callable[[], None]:
        def run() -> None:
            try:
                fn()
            except Exception as exc:  # a source's bug must not kill the publishing node
                self._warn(fn.__name__, f"{fn.__name__} skipped: {type(exc).__name__}: {exc}")
        return run

    def _count(self, topic: str) -> None:
        self.published[topic] = self.published.get(topic, 0) + 1

    def _stamp(self, model_stamp: float) -> float:
        if self.use_model_stamps and math.isfinite(model_stamp):
            return model_stamp
        return self.now()

    # ---- publications (also callable directly, e.g. by a bridge after each sim step) ----
    def publish_persons(self, model: SceneModel | None = None) -> None:
        model = model or self.source()
        self._persons_pub.publish(encode_persons(model.persons, self._stamp(model.stamp),
                                                 self.ros.frames.map))
        self._count(self.ros.topics.persons)

    def publish_objects(self, model: SceneModel | None = None) -> None:
        model = model or self.source()
        poses, meta = encode_objects(model.objects, self._stamp(model.stamp), self.ros.frames.map)
        self._objects_pub.publish(poses)
        self._meta_pub.publish(meta)
        self._count(self.ros.topics.objects)

    def publish_robot(self, model: SceneModel | None = None) -> None:
        model = model or self.source()
        if model.robot is None:
            return
        msg = encode_robot_estimate(model.robot, self.ros.frames.map)
        if not self.use_model_stamps:
            msg.header.stamp = self.node.get_clock().now().to_msg()
        self._robot_pub.publish(msg)
        self._count(self.ros.topics.robot_estimate)

    def publish_markers(self, model: SceneModel | None = None) -> None:
        model = model or self.source()
        layout = self.layout_source() if self.layout_source is not None else None
        goal = self.goal_source() if self.goal_source is not None else None
        stamp = self._stamp(model.stamp)
        self._markers_pub.publish(scene_markers(model, stamp, self.ros.frames.map, layout, goal))
        self._count(self.ros.topics.markers)
        if goal is not None and np.all(np.isfinite(np.asarray(goal, dtype=float)[:3])):
            self._goal_pub.publish(encode_goal(goal, stamp, self.ros.frames.map))
            self._count(self.ros.topics.anticipated_goal)

    def publish_virtual_cloud(self) -> None:
        if self.virtual_cloud_source is None:
            return
        points, stamp = self.virtual_cloud_source()
        self._cloud_pub.publish(encode_virtual_cloud(points, self._stamp(stamp),
                                                     self.ros.frames.base))
        self._count(self.ros.topics.virtual_cloud)

    def publish_all(self) -> None:
        """Publishes everything once from one call of the source."""
        model = self.source()
        self.publish_persons(model)
        self.publish_objects(model)
        self.publish_robot(model)
        self.publish_markers(model)

