<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>node_runtime</name>
  <version>0.1.0</version>
  <description>Shared rclpy runtime for every node of the workspace: run_node (clean Ctrl-C/SIGTERM, one-line errors), declared parameters with ranges, the lean spinner</description>
  <maintainer email="dev@capacity.example">Capacity team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
