<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_msgs</name>
  <version>0.1.0</version>
  <description>
    Messages, services and actions of the hp-twin hydro-pneumatic suspension digital twin:
    strut and suspension parameters, road excitation, ride state, run metrics, optimiser
    progress, parameter services, batch evaluation and the episode action.
    SI units, unit-suffixed field names, corner arrays ordered FL, FR, RL, RR.
  </description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>builtin_interfaces</depend>
  <depend>std_msgs</depend>
  <depend>diagnostic_msgs</depend>
  <depend>action_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
