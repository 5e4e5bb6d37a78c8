<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_live</name>
  <version>0.1.0</version>
  <description>Live view of hp-twin: a Foxglove WebSocket bridge node (raw CDR with ros2msg schemas, on the foxglove-sdk package), Foxglove/Lichtblick layouts, the strut-health page and its node, and ros2cli-style terminal tools (topic, service, param, node).</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>hp_sim</exec_depend>
  <exec_depend>hp_bag</exec_depend>
  <exec_depend>hp_msgs</exec_depend>
  <exec_depend>hp_ros</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!-- Also needed, from pip (see ros2_ws/requirements.txt): foxglove-sdk. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
