<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>capacity_maps</name>
  <version>0.1.0</version>
  <description>Off-line capacity maps of the dual-arm cell on Dask: carriable mass over object poses, operator paths inside the carriable region, base placement</description>
  <maintainer email="dev@capacity.example">Capacity team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>capacity_core</exec_depend>
  <exec_depend>capacity_ros</exec_depend>
  <exec_depend>dual_arm_sim</exec_depend>
  <exec_depend>node_runtime</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
