"""The simulator on ROS 2: what a robot and a sensor network would publish and serve, played by
the simulated lab, so that :class:`~anticipate.robot.ros2.backend.Ros2Robot` can be tried and
tested without a robot (``anticipate sim-bridge``).

Modules: :mod:`.bridge` (``SimBridge``, the lab on ROS 2), :mod:`.robot_side_node`
(``RobotSideNode``, the robot's half of the wire), :mod:`.lockstep` (the bridge waiting for the
robot's ticks), :mod:`.camera_schedule` (when the bridge renders a head frame),
:mod:`.joint_report` (the simulated joints as a real driver reports them), :mod:`.playback`
(received trajectories played on the simulated joints), :mod:`.ground_truth` (the evaluation-only
ground truth topic), :mod:`.stats` (what the bridge measured), :mod:`.camera_feed` (the
backend's side of the simulated head camera), :mod:`.tf_broadcast` (the simulated robot's TF and
robot description), :mod:`.initial_pose` (``/initialpose`` re-seeding the lab's localisation),
:mod:`.actuation` (the backend's commands on the simulated robot), :mod:`.navigate_server` and
:mod:`.trajectory_servers` (the ``NavigateToPose`` and ``FollowJointTrajectory`` action servers),
:mod:`.action_goals` (how they end a goal without blocking the loop);
``sim_robot.yaml``, the backend's ROS 2 config for the simulated robot (``anticipate run
--ros-config sim``).
"""

__all__: list[str] = []
