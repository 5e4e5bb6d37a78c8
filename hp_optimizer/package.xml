<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_optimizer</name>
  <version>0.1.0</version>
  <description>
    Optimisers of the hp-twin digital twin: the Kepler optimisation algorithm and GA, PSO
    and GWO baselines behind one ask/tell interface (pure numpy core), and the thin rclpy
    node that tunes the simulator's struts through its services.
  </description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>hp_msgs</exec_depend>
  <exec_depend>hp_sim</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
