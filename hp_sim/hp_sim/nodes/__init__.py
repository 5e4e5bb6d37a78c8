"""ROS 2 nodes of hp_sim: thin rclpy adapters, each run as a console script (`ros2 run hp_sim NAME`)."""
