"""The ROS 2 Jazzy backend: the only place in the project's robot side that imports rclpy.

Importing this package loads nothing: :mod:`.config` (topics, frames, QoS) is pure Python, and
every module that loads rclpy says so. Before the first ``rclpy.init`` a process calls
:func:`~anticipate.robot.ros2.environment.prepare_environment` (:func:`.node_base.init_context`
does), which keeps DDS discovery on this machine unless the environment says otherwise.

Modules, one per ROS primitive or concept:

- :mod:`.environment`: the DDS environment defaults and :func:`check_rclpy`;
- :mod:`.config`: topics, frames, QoS, joint names (pure);
- :mod:`.messages`, :mod:`.sensor_messages`: numpy <-> messages (pure);
- :mod:`.scene_codec`, :mod:`.markers`: the scene model <-> messages, and its RViz markers (pure);
- :mod:`.node_base`: a node's context and life cycle, throttled warnings;
- :mod:`.state`: the robot state ``Ros2Robot`` subscribes to;
- :mod:`.joint_goal`, :mod:`.navigation`, :mod:`.service_call`: the handles of long actions
  (controller trajectories, Nav2 goals, service calls); :mod:`.nav_action` and
  :mod:`.nav_goal_pose`, Nav2's ``NavigateToPose`` action and its ``goal_pose`` topic;
  :mod:`.trajectory_action`, one ``FollowJointTrajectory`` goal, and :mod:`.trajectory_sender`,
  the backend's trajectory clients; :mod:`.controllers`, the joint trajectory controllers both
  halves of the wire use (pure);
- :mod:`.arm_motion`: arm motion requests as controller trajectories;
- :mod:`.arm_kinematics`: the arm kinematics the backend needs;
- :mod:`.backend`: ``Ros2Robot``, the robot interface over ROS 2;
- :mod:`.sensor_network_node`: ``SensorNetworkNode``, the scene model's publisher;
- :mod:`.tf_buffer`, :mod:`.tf_messages`: a TF buffer of frames with time interpolation (pure),
  and ``tf2_msgs/TFMessage`` into and out of it;
- :mod:`.urdf_tree`: a URDF's frames and forward kinematics (pure);
- :mod:`.robot_frames`: TF and the robot description as a node sees them (the camera pose);
- :mod:`.tf_broadcast`, :mod:`.robot_state_publisher`: publishing TF, and a URDF's frames on it;
- :mod:`.initial_pose_relay`: the sensor network's robot estimate to AMCL when AMCL is lost;
- :mod:`.interfaces`: the interface files whose type support ``make venv`` generates.

The simulator's side of the wire (the robot-side node, the bridge) lives in
:mod:`anticipate.sim.ros2`.
"""

__all__: list[str] = []
