<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dual_arm_sim</name>
  <version>0.1.0</version>
  <description>MuJoCo simulation of two torque-controlled Panda arms carrying a load (the robot)</description>
  <maintainer email="dev@capacity.example">Capacity team</maintainer>
  <license>Apache-2.0</license>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>capacity_core</exec_depend>
  <exec_depend>pair_controller</exec_depend>
  <exec_depend>node_runtime</exec_depend>
  <exec_depend>capacity_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
