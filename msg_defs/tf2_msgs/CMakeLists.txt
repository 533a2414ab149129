cmake_minimum_required(VERSION 3.21)
project(tf2_msgs)

# A stand-in for the real tf2_msgs, which is not on the Python registry: TFMessage, field for
# field as in ROS 2 Jazzy's tf2_msgs. Built into the wheels' venv by scripts/setup.sh only;
# colcon skips this folder (COLCON_IGNORE), so that on a native install the real package is used.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(geometry_msgs REQUIRED)
include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/ros_wheels_python_includes.cmake")

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TFMessage.msg"
  DEPENDENCIES geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
