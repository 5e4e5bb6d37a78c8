"""MCAP logging of hp-twin: rosbag2-compatible bags that ROS tools, Foxglove and rosbags open.

Pure (no rclpy): :mod:`.writer` (BagWriter, over the lean :mod:`.mcap_file` writer),
:mod:`.reader` (BagReader, telemetry arrays, road, run configuration), :mod:`.ride_codec`
(RideState <-> telemetry rows), :mod:`.qos`, :mod:`.run_config`, :mod:`.schema`,
:mod:`.recover` (``hp-recover``) and :mod:`.score` (``hp-score``). ROS nodes, importing rclpy
only when they run: :mod:`.recorder` (``hp-record``) and :mod:`.player` (``hp-play``).
"""
