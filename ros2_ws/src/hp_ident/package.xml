<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_ident</name>
  <version>0.1.0</version>
  <description>Strut identification from vehicle telemetry (no ROS needed): the telemetry bridge (default convention, YAML telemetry maps, rosbag2 / bare MCAP / CSV readers, alignment with a data-quality report), road-free strut and body fits, the output-error fit of the twin through hp_optimizer, health verdicts, hp-identify and the synthetic-telemetry generator hp-virtual-truck.</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hp_sim</exec_depend>
  <exec_depend>hp_optimizer</exec_depend>
  <exec_depend>hp_bag</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-can</exec_depend>
  <exec_depend>python3-cantools</exec_depend>
  <exec_depend>python3-asammdf</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
