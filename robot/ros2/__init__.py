"""The ROS 2 Jazzy backend: the only place in the project that imports rclpy.

Importing this package prepares the process for DDS before rclpy is loaded:

- ``ROS_AUTOMATIC_DISCOVERY_RANGE`` defaults to ``LOCALHOST`` (discovery never leaves the machine
  unless you ask for it: on a real robot set ``ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET`` yourself);
- the native libraries of the PyPI ROS 2 wheels are found by ``ros_wheels_bootstrapper`` (a
  ``.pth`` hook that sets ``LD_LIBRARY_PATH`` and re-executes the interpreter once at start-up),
  so nothing has to be sourced by hand. :func:`check_rclpy` reports what is missing otherwise.

Modules: :mod:`.config` (topics, frames, QoS; pure), :mod:`.messages` (numpy <-> messages),
:mod:`.scene_codec` (scene model <-> messages), :mod:`.backend` (``Ros2Robot``),
:mod:`.sensor_network_node` (``SensorNetworkNode``), :mod:`.robot_side_node` (``RobotSideNode``,
the robot's half of the wire for a simulator bridge).
"""

from __future__ import annotations

import os

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")

__all__ = ["check_rclpy", "Ros2Robot", "Ros2TimeoutError", "SensorNetworkNode", "RobotSideNode",
           "Ros2Config", "load_ros2_config"]


def check_rclpy() -> str | None:
    """None when rclpy and the message packages import, else a one-line reason."""
    try:
        import rclpy  # noqa: F401
        import geometry_msgs.msg, nav_msgs.msg, sensor_msgs.msg, std_srvs.srv  # noqa: E401,F401
        import trajectory_msgs.msg, visualization_msgs.msg  # noqa: E401,F401
    except ImportError as exc:  # the wheels' native libraries or a message package are missing
        return (f"ROS 2 (rclpy) is not usable in this Python: {exc}. Install the ROS 2 Jazzy "
                f"wheels into the venv or source /opt/ros/jazzy/setup.bash")
    return None


def __getattr__(name: str):
    # Lazy: `import anticipate.robot.ros2.config` must not load rclpy.
    if name in ("Ros2Robot", "Ros2TimeoutError"):
        from anticipate.robot.ros2 import backend
        return getattr(backend, name)
    if name == "SensorNetworkNode":
        from anticipate.robot.ros2.sensor_network_node import SensorNetworkNode
        return SensorNetworkNode
    if name == "RobotSideNode":
        from anticipate.robot.ros2.robot_side_node import RobotSideNode
        return RobotSideNode
    if name in ("Ros2Config", "load_ros2_config"):
        from anticipate.robot.ros2 import config
        return getattr(config, name)
    raise AttributeError(name)
