"""ROS 2 node of hp_optimizer: a thin rclpy adapter, run as a console script (`ros2 run hp_optimizer optimizer`)."""
