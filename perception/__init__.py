"""Perception: the sensor network's scene model and the robot's onboard grasp perception.

Pure modules (numpy, opencv, filterpy, trimesh, scipy): they never import pybullet or rclpy.

- Tables in one external view: ``tables`` (the pipeline) and its stages ``mask_quadrilateral``,
  ``edge_lines``, ``plane_pnp``, ``table_checks`` and ``icp``.
- Chairs in one view: ``chairs``.
- Persons: ``keypoint_views`` (detections, stacked views), ``triangulation`` (multi-view
  keypoints) and ``persons`` (tracks).
- Objects over views and time: ``fusion``; constant-velocity Kalman building blocks: ``tracking``.
- The robot seen from outside: ``robot_pose`` (one step's fit) and ``robot_pose_tracker``;
  the robot side's localization filter: ``localization``.
- Onboard grasp perception: ``grasp``; detectors: ``detector``; camera geometry: ``pointcloud``.
"""

__all__: list[str] = []
