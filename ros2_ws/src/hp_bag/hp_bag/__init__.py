"""hp_bag: rosbag2-compatible MCAP logging that knows nothing of trucks.

Pure (no rclpy): :mod:`.mcap_file` (lean MCAP file writer), :mod:`.writer` (BagWriter: a
rosbag2 bag directory), :mod:`.reader` (BagReader), :mod:`.schema` (``ros2msg`` schema text
through the ament index), :mod:`.qos` (rosbag2's QoS profiles), :mod:`.cdr` (header stamps
and fast columnar decoding from CDR bytes), :mod:`.recover` (``hp-recover``). ROS nodes,
importing rclpy only when they run: :mod:`.recorder` (``hp-record``) and :mod:`.player`
(``hp-play``); :mod:`.messages` resolves generated classes by type name.

On a full ROS 2 install, ``ros2 bag record/play`` and ``rosbag2_py`` can replace this
package: the twin's own log code (``hp_ros.telemetry``) only needs a bag's messages and
its metadata records.
"""
