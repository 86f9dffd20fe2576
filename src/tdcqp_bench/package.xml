<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tdcqp_bench</name>
  <version>0.1.0</version>
  <description>The budgets of tdcqp measured: tdcqp bench, the floor under the graph figures, the tick benches.</description>
  <maintainer email="dev@tdcqp.org">tdcqp developers</maintainer>
  <license>BSD-3-Clause</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>tdcqp_core</exec_depend>
  <exec_depend>tdcqp_msgs</exec_depend>
  <exec_depend>hexa_sim</exec_depend>
  <exec_depend>tdcqp_nmpc</exec_depend>
  <exec_depend>tdcqp_inner</exec_depend>
  <exec_depend>tdcqp_bringup</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-proxsuite-pip</exec_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
