<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>capacity_core</name>
  <version>0.1.0</version>
  <description>Force polytopes and residual force capacity of serial arms (Skuric, Padois, Daney, ICRA 2021): pure Python, no ROS</description>
  <maintainer email="dev@capacity.example">Capacity team</maintainer>
  <license>Apache-2.0</license>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
