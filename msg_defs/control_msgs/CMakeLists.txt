cmake_minimum_required(VERSION 3.21)
project(control_msgs)

# A stand-in for the real control_msgs, which is not on the Python registry: the interfaces
# tray_transport uses, field for field as in ROS 2 Jazzy's control_msgs 5.x. Built into the
# wheels' venv by scripts/setup.sh only; colcon skips this folder (COLCON_IGNORE), so that on a
# native install the real package is used.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/ros_wheels_python_includes.cmake")

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/JointTolerance.msg"
  "msg/JointComponentTolerance.msg"
  "action/FollowJointTrajectory.action"
  DEPENDENCIES action_msgs builtin_interfaces std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
