<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pair_controller</name>
  <version>0.1.0</version>
  <description>The 1 kHz torque controller of a pair of torque-controlled arms sharing a load (robot-side user code: state in, torques out); no ROS, no MuJoCo</description>
  <maintainer email="dev@capacity.example">Capacity team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>capacity_core</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
