# ROS 2 wiring of a PAL TIAGo++ (ROS 2 Jazzy, ros2_control, Nav2 + AMCL): the defaults of
# anticipate.robot.ros2.config.Ros2Config. Copy this file, edit what differs on your robot and
# load it with anticipate.robot.ros2.config.load_ros2_config(path). Unknown keys are errors.
topics:
  cmd_vel: /mobile_base_controller/cmd_vel
  cmd_vel_stamped: true
  joint_states: /joint_states
  odom: /mobile_base_controller/odom
  map_pose: /amcl_pose
  goal_pose: /goal_pose
  virtual_cloud: /anticipate/virtual_obstacles
  arm_trajectory: {left: /arm_left_controller/joint_trajectory, right: /arm_right_controller/joint_trajectory}
  head_trajectory: /head_controller/joint_trajectory
  gripper_trajectory: {left: /gripper_left_controller/joint_trajectory, right: /gripper_right_controller/joint_trajectory}
  compliance_service: /arm_compliance/set_enabled
  compliance_payload: /arm_compliance/payload_kg
  rgb: /head_front_camera/rgb/image_raw
  depth: /head_front_camera/depth_registered/image_raw
  camera_info: /head_front_camera/rgb/camera_info
  scan: /scan_raw
  map: /map
  persons: /sensor_network/persons
  objects: /sensor_network/objects
  objects_meta: /sensor_network/objects_meta
  robot_estimate: /sensor_network/robot_pose
  initial_pose: /initialpose
  markers: /sensor_network/markers
  anticipated_goal: /anticipate/anticipated_goal
  touchscreen: /touchscreen/input
  tf: /tf
  tf_static: /tf_static
  robot_description: /robot_description
frames: {map: map, odom: odom, base: base_link, camera: head_front_camera_rgb_optical_frame}
qos: {sensor_reliability: best_effort, depth: 10, map_transient_local: true, map_pose_transient_local: true}
joints:
  arms:
    left: [arm_left_1_joint, arm_left_2_joint, arm_left_3_joint, arm_left_4_joint, arm_left_5_joint, arm_left_6_joint,
      arm_left_7_joint]
    right: [arm_right_1_joint, arm_right_2_joint, arm_right_3_joint, arm_right_4_joint, arm_right_5_joint,
      arm_right_6_joint, arm_right_7_joint]
  torso: [torso_lift_joint]
  head: [head_1_joint, head_2_joint]
  grippers:
    left: [gripper_left_left_finger_joint, gripper_left_right_finger_joint]
    right: [gripper_right_left_finger_joint, gripper_right_right_finger_joint]
  gripper_open: 0.044
  gripper_closed: 0.0
head:
  pan_origin: [0.18, 0.0, 1.25]
  tilt_sign: 1.0
  pan_limits: [-1.24, 1.24]
  tilt_limits: [-0.98, 0.79]
behaviour: {command_rate: 20.0, joint_tolerance: 0.02, trajectory_time_tolerance: 1.0, trajectory_sample_period: 0.1,
  default_joint_speed: 0.6, gripper_tolerance: 0.002, gripper_duration: 1.0, grasp_min_opening: 0.003,
  grasp_stall_velocity: 0.002, grasp_stall_time: 0.15, goal_update_threshold: 0.05, nav_min_progress: 0.05, state_timeout: 5.0,
  warn_throttle: 2.0, odom_history: 3.0, use_odom_as_map: false, virtual_cloud_stale: 1.0, tf_cache_time: 10.0}
# the sensor network's robot estimate re-seeds AMCL only when the two disagree (initial_pose_relay)
relay: {enabled: true, distance: 0.5, yaw: 0.5, consecutive: 3, min_interval: 5.0}
# Nav2's NavigateToPose action (interface: goal_pose for a stack without it)
navigation: {interface: action, action: /navigate_to_pose, behavior_tree: null, server_timeout: 5.0,
  no_progress_timeout: 60.0}
# the ros2_control joint trajectory controllers' FollowJointTrajectory actions (interface: topic
# for their joint_trajectory topics); tolerances per joint name, unlisted joints take
# behaviour.joint_tolerance (goal; fingers: gripper_tolerance) and the controller's own (path)
controllers:
  interface: action
  arm: {left: /arm_left_controller/follow_joint_trajectory, right: /arm_right_controller/follow_joint_trajectory}
  head: /head_controller/follow_joint_trajectory
  torso: /torso_controller/follow_joint_trajectory
  gripper: {left: /gripper_left_controller/follow_joint_trajectory, right: /gripper_right_controller/follow_joint_trajectory}
  goal_tolerance: {}
  path_tolerance: {}
  server_timeout: 5.0
  cmd_vel_timeout: 0.5
laser_origin: [0.202, 0.0, 0.099]
