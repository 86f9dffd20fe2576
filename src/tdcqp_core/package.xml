<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tdcqp_core</name>
  <version>0.1.0</version>
  <description>ROS-free library of tdcqp: vehicle description and allocation matrix, quaternion functions, nominal model (2), filters, reference trajectories, tracking metrics.</description>
  <maintainer email="dev@tdcqp.org">tdcqp developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-casadi-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
