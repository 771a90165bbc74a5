"""Perception: the sensor network's scene model and the robot's onboard grasp perception.

Pure modules (numpy, opencv, filterpy, trimesh, scipy): they never import pybullet or rclpy.
See ``tables`` (per-view table pose), ``chairs``, ``persons`` (multi-view keypoints + tracks),
``fusion`` (cross-view fusion + object tracks), ``robot_pose``, ``grasp`` and ``detector``.
"""

from anticipate.perception.persons import filter_outlier

__all__ = ["filter_outlier"]
