<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_ros</name>
  <version>0.2.0</version>
  <description>The ROS 2 adapters of hp-twin: the road, simulator and optimiser nodes (thin wiring over hp_sim and hp_optimizer), message conversions, and the twin's own telemetry in logs (RideState codec, run-configuration record, ride-log readers, hp-score).</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>hp_msgs</exec_depend>
  <exec_depend>hp_sim</exec_depend>
  <exec_depend>hp_optimizer</exec_depend>
  <exec_depend>hp_bag</exec_depend>
  <exec_depend>hp_ident</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
