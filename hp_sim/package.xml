<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_sim</name>
  <version>0.2.0</version>
  <description>The physics core of hp-twin (no ROS): the nonlinear hydro-pneumatic strut, the 7-DOF mining-truck ride model, ISO 8608 roads, ride metrics and the one scorer that turns metrics into fitness. Pure numpy/scipy/numba.</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <!-- Also needed, from pip (see ros2_ws/requirements.txt): numba. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
