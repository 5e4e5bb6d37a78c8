<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hp_optimizer</name>
  <version>0.2.0</version>
  <description>The optimiser core of hp-twin (no ROS): the Kepler optimisation algorithm and GA, PSO, GWO and random-search baselines behind one ask/tell interface, the paper's strut-tuning problem, and the optimisation-run state object that the ROS node wires.</description>
  <maintainer email="maintainers@users.noreply.hptwin.example">hp-twin maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>hp_sim</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
