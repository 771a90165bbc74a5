"""The topics of ``run.mcap``: name, message type, rate, QoS (docs/recording.md).

================================= ============================================= ========== ========
topic                             type                                          rate       QoS
================================= ============================================= ========== ========
``/clock``                        ``rosgraph_msgs/msg/Clock``                   10 Hz      reliable
``/tf``                           ``tf2_msgs/msg/TFMessage``                    20 Hz      tf
``/tf_static``                    ``tf2_msgs/msg/TFMessage``                    once       latched
``/map``                          ``nav_msgs/msg/OccupancyGrid``                once       latched
``/local_costmap/costmap``        ``nav_msgs/msg/OccupancyGrid``                2 Hz       reliable
``/anticipate/virtual_obstacles`` ``sensor_msgs/msg/PointCloud2``               2 Hz       reliable
``/persons/keypoints``            ``sensor_msgs/msg/PointCloud2``               10 Hz      reliable
``/plan``                         ``nav_msgs/msg/Path``                         1 Hz       reliable
``/scene/markers``                ``visualization_msgs/msg/MarkerArray``        2 Hz       reliable
``/odom``                         ``nav_msgs/msg/Odometry``                     20 Hz      reliable
``/joint_states``                 ``sensor_msgs/msg/JointState``                10 Hz      reliable
``/tree/snapshots``               ``py_trees_ros_interfaces/msg/BehaviourTree`` every tick latched
================================= ============================================= ========== ========

The recorder writes after the tree's ticks, so a rate is at most the tick rate (``tree.tick_rate``,
20 Hz by default); a topic is due on a fixed grid of simulated time from the first tick (every
``1 / rate`` s), and a topic "once" is written at the first tick its data is there. ``/plan`` is
written only while the robot has a global plan, ``/local_costmap/costmap`` and
``/anticipate/virtual_obstacles`` only when the backend exposes them (the simulated lab does).

QoS is the profile a player offers (``ros2 bag play`` reads it from the channel's
``offered_qos_profiles``): ``reliable`` keep last 10, volatile; ``tf`` keep last 100, reliable,
volatile; ``latched`` keep last 1, reliable, transient local, so late subscribers (RViz's TF
listener for ``/tf_static``, a map display, py_trees_ros's tree watcher) get the message. They
are the profiles of :mod:`anticipate.robot.ros2.qos` (``reliable``, ``tf``, ``latched``), written
without importing rclpy.
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["EVERY_TICK", "QOS_DEPTHS", "Topic", "TOPICS", "TOPIC_NAMES", "topic", "offered_qos_profiles"]

EVERY_TICK = "tick"
"""The rate of a topic written after every tick."""

QOS_DEPTHS = {"reliable": 10, "tf": 100, "latched": 1}
"""History depth of each QoS profile of the table."""


@dataclass(frozen=True)
class Topic:
    """One topic of the recording.

    Attributes:
        name: Topic name.
        type: Message type (``pkg/msg/Type``).
        rate: Messages per simulated second (at most the tick rate), :data:`EVERY_TICK`, or None
            (once).
        qos: ``reliable``, ``tf`` or ``latched`` (see the module).
        what: What it carries.
    """

    name: str
    type: str
    rate: float | str | None
    qos: str
    what: str

    @property
    def latched(self) -> bool:
        """Offered transient local (late subscribers get the last message)."""
        return self.qos == "latched"

    def period(self, tick_rate: float) -> float | None:
        """Seconds between two messages (None: once)."""
        if self.rate is None:
            return None
        if self.rate == EVERY_TICK:
            return 1.0 / tick_rate
        return 1.0 / min(float(self.rate), tick_rate)


TOPICS: tuple[Topic, ...] = (
    Topic("/clock", "rosgraph_msgs/msg/Clock", 10.0, "reliable", "the simulated time"),
    Topic("/tf", "tf2_msgs/msg/TFMessage", 20.0, "tf",
          "map -> odom, odom -> base_link, base_link -> the head camera's optical frame"),
    Topic("/tf_static", "tf2_msgs/msg/TFMessage", None, "latched",
          "base_link -> the laser, map -> each external camera's optical frame"),
    Topic("/map", "nav_msgs/msg/OccupancyGrid", None, "latched", "the static map (walls)"),
    Topic("/local_costmap/costmap", "nav_msgs/msg/OccupancyGrid", 2.0, "reliable",
          "the robot's local anticipatory cost map (laser, furniture, walls and the virtual cloud)"),
    Topic("/anticipate/virtual_obstacles", "sensor_msgs/msg/PointCloud2", 2.0, "reliable",
          "Alg. 1's virtual cloud of predicted persons, in base_link"),
    Topic("/persons/keypoints", "sensor_msgs/msg/PointCloud2", 10.0, "reliable",
          "every tracked person's keypoints in map (fields x, y, z, track_id, ...)"),
    Topic("/plan", "nav_msgs/msg/Path", 1.0, "reliable", "the global plan while navigating"),
    Topic("/scene/markers", "visualization_msgs/msg/MarkerArray", 2.0, "reliable",
          "walls, furniture (estimated), furniture_truth (simulation), slots, predicted_persons, "
          "cameras"),
    Topic("/odom", "nav_msgs/msg/Odometry", 20.0, "reliable", "the odometry (odom -> base_link)"),
    Topic("/joint_states", "sensor_msgs/msg/JointState", 10.0, "reliable", "the joint positions"),
    Topic("/tree/snapshots", "py_trees_ros_interfaces/msg/BehaviourTree", EVERY_TICK, "latched",
          "the tree after every tick, as py_trees_ros publishes it"),
)
"""Every topic a recording can hold."""

TOPIC_NAMES = tuple(t.name for t in TOPICS)

_BY_NAME = {t.name: t for t in TOPICS}


def topic(name: str) -> Topic:
    """The topic called ``name`` (``KeyError`` if none)."""
    return _BY_NAME[name]


# rmw's "infinite" duration as rosbag2 (Jazzy) writes it
_INFINITE = "\n    sec: 9223372036\n    nsec: 854775807"


def offered_qos_profiles(qos: str) -> str:
    """A channel's ``offered_qos_profiles``: the profile ``qos`` in rosbag2's YAML (Jazzy's
    format, policies by name)."""
    durability = "transient_local" if qos == "latched" else "volatile"
    return (f"- history: keep_last\n  depth: {QOS_DEPTHS[qos]}\n  reliability: reliable\n"
            f"  durability: {durability}\n  deadline:{_INFINITE}\n  lifespan:{_INFINITE}\n"
            f"  liveliness: automatic\n  liveliness_lease_duration:{_INFINITE}\n"
            "  avoid_ros_namespace_conventions: false\n")
