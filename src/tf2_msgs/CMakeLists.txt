cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# ROS 2's tf2_msgs/TFMessage, the same definition (so the same type hash: RViz, Foxglove and tf2 on a real
# ROS install read it), built here only because the PyPI ROS wheels lack tf2_msgs. launch_scripts/setup.sh
# skips this package where the system already has tf2_msgs.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
