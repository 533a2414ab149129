cmake_minimum_required(VERSION 3.21)
project(tray_transport_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(action_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)
include("${CMAKE_CURRENT_SOURCE_DIR}/../cmake/ros_wheels_python_includes.cmake")

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TransportObject.msg"
  "msg/TrayObjects.msg"
  "msg/AudioChunk.msg"
  "msg/SlipEvent.msg"
  "msg/FrictionModel.msg"
  "msg/ObjectTruth.msg"
  "srv/PlanTransport.srv"
  "srv/SetObjects.srv"
  "srv/TrainFrictionModel.srv"
  "action/ExecuteTransport.action"
  DEPENDENCIES action_msgs builtin_interfaces geometry_msgs sensor_msgs std_msgs trajectory_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
