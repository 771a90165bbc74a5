# ROS 2 wiring of the project's simulated TIAGo++ (robot/models/tiago.urdf) as `anticipate
# sim-bridge` serves it: the same topics and joints as robot/ros2/ros2_defaults.yaml, the model's
# own head and laser geometry. Use it on the backend's side: `anticipate run --backend ros2
# --ros-config sim`.
frames: {camera: head_camera_optical_frame}   # the model's optical frame (TF from the bridge)
head:                                # look-at aims with these; the camera pose comes from TF
  pan_origin: [-0.02, 0.0, 1.24]     # head_2 (tilt) axis on the pan axis, base_link
  tilt_sign: -1.0                    # positive head_2_joint looks down in the model
  pan_limits: [-1.24, 1.24]
  tilt_limits: [-0.98, 1.2]
laser_origin: [0.2, 0.0, 0.1]
# The bridge publishes reliably and renders a head frame only while the robot stands still; a
# best-effort subscription loses a whole depth image (many UDP fragments) when one fragment is
# dropped: take the sensors reliably.
qos: {sensor_reliability: reliable}
