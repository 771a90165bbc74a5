"""The sensor network on ROS 2: publishes the scene model M at fixed rates.

``SensorNetworkNode(source)`` calls ``source()`` for the newest :class:`~anticipate.scene.SceneModel`
and publishes, each on its own timer (rates from ``config.perception`` unless given), all outbound
with reliable QoS (encodings in :mod:`~anticipate.robot.ros2.scene_codec`):

- ``topics.persons`` (``sensor_msgs/PointCloud2``, ``perception.person_rate``): the persons;
- ``topics.objects`` + ``topics.objects_meta`` (``geometry_msgs/PoseArray`` + ``std_msgs/String``
  JSON sidecar, ``perception.object_rate``): the objects;
- ``topics.robot_estimate`` (``geometry_msgs/PoseWithCovarianceStamped`` in ``map``, by default
  ``/sensor_network/robot_pose``, ``perception.robot_rate``): the robot pose estimate;
- ``topics.markers`` (``visualization_msgs/MarkerArray``, ``marker_rate``): RViz markers
  (:mod:`~anticipate.robot.ros2.markers`), with ``topics.anticipated_goal``
  (``geometry_msgs/PoseStamped``) when ``goal_source`` gives a goal;
- ``topics.virtual_cloud`` (``sensor_msgs/PointCloud2`` in ``base_link``,
  ``alg1.publish_rate``): Alg. 1's cloud, when ``virtual_cloud_source`` is given.

With ``relay.enabled`` it also runs the :class:`~anticipate.robot.ros2.initial_pose_relay.InitialPoseRelay`
(subscribing ``topics.map_pose`` and ``topics.odom``, publishing ``topics.initial_pose``): AMCL is re-seeded
with the estimate only when it disagrees with it beyond a threshold.

It runs alone (its own context and executor, :meth:`~SensorNetworkNode.spin`) or inside a host's
context (pass ``context=``, then add :attr:`~SensorNetworkNode.node` to the host's executor).
Errors in a source are logged and the publication skipped; the node never dies of bad data.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence

import numpy as np
from geometry_msgs.msg import PoseArray, PoseStamped, PoseWithCovarianceStamped
from rclpy.context import Context
from sensor_msgs.msg import PointCloud2
from std_msgs.msg import String
from visualization_msgs.msg import MarkerArray

from anticipate.config import Config
from anticipate.robot.ros2 import qos as qos_profiles
from anticipate.robot.ros2.config import Ros2Config
from anticipate.robot.ros2.initial_pose_relay import InitialPoseRelay
from anticipate.robot.ros2.markers import scene_markers
from anticipate.robot.ros2.node_base import HostedNode, ThrottledWarnings
from anticipate.robot.ros2.scene_codec import (
    encode_goal,
    encode_objects,
    encode_persons,
    encode_robot_estimate,
    encode_virtual_cloud,
)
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
        relay: Run the AMCL re-seed relay (None: ``ros.relay.enabled``).
    """

    def __init__(self, source: Callable[[], SceneModel], config: Config | None = None,
                 ros: Ros2Config | None = None, *, node_name: str = "anticipate_sensor_network",
                 context: Context | None = None, domain_id: int | None = None,
                 layout_source: Callable[[], Layout | None] | None = None,
                 goal_source: Callable[[], Sequence[float] | None] | None = None,
                 virtual_cloud_source: Callable[[], tuple[np.ndarray, float]] | None = None,
                 person_rate: float | None = None, object_rate: float | None = None,
                 robot_rate: float | None = None, marker_rate: float = 5.0,
                 use_model_stamps: bool = False, relay: bool | None = None) -> None:
        self.config = config or Config()
        self.ros = ros or Ros2Config()
        self.source = source
        self.layout_source = layout_source
        self.goal_source = goal_source
        self.virtual_cloud_source = virtual_cloud_source
        self.use_model_stamps = use_model_stamps
        self.published: dict[str, int] = {}
        """Messages published, by topic."""
        super().__init__(node_name, context, domain_id)
        self._warn = ThrottledWarnings(self.node, 2.0)

        t, p = self.ros.topics, self.config.perception
        qos = qos_profiles.reliable(self.ros.qos.depth)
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
        self.relay = InitialPoseRelay(node, self.ros) \
            if (self.ros.relay.enabled if relay is None else relay) else None
        """The AMCL re-seed relay (None: not run)."""

    # ---- helpers ------------------------------------------------------------------------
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

