<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_bag</name>
  <version>0.2.0</version>
  <description>Generic rosbag2-compatible MCAP logging (knows nothing of trucks): bag writer and reader, ros2msg schemas, QoS profiles, recovery, and the recorder and player nodes. Replaceable by rosbag2_py and ros2 bag on a full ROS 2 install.</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!-- Also needed, from pip (see ros2_ws/requirements.txt): mcap, mcap-ros2-support, zstandard. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
