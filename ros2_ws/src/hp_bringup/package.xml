<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_bringup</name>
  <version>0.2.0</version>
  <description>Bring-up of hp-twin: launch descriptions and the hp-launch launcher, the main job (the study through ROS) and its report (hp-report).</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hp_msgs</exec_depend>
  <exec_depend>hp_ros</exec_depend>
  <exec_depend>hp_bag</exec_depend>
  <exec_depend>hp_sim</exec_depend>
  <exec_depend>hp_optimizer</exec_depend>
  <exec_depend>hp_live</exec_depend>
  <exec_depend>hp_ident</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
