"""The robot contract: the interface every backend implements (:mod:`.interface`), the robot
models' facts (:mod:`.model`, with the URDFs in ``models/``), and the ROS 2 backend (:mod:`.ros2`)."""
