cmake_minimum_required(VERSION 3.16)
project(tray_transport_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(std_msgs REQUIRED)
find_package(trajectory_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TransportObject.msg"
  "msg/AudioChunk.msg"
  "msg/SlipEvent.msg"
  "msg/FrictionModel.msg"
  "msg/ObjectTruth.msg"
  "srv/PlanTransport.srv"
  "srv/SetObjects.srv"
  "srv/TrainFrictionModel.srv"
  DEPENDENCIES builtin_interfaces geometry_msgs sensor_msgs std_msgs trajectory_msgs
)

# The registry's ROS wheels export their *__rosidl_generator_py targets with the include
# folders of the machine that built them (/opt/python/cp311-cp311/...). Where a listed
# folder does not exist here, point the target at this Python's and NumPy's headers instead.
# On a native ROS install every folder exists and nothing changes.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
foreach(_dep builtin_interfaces geometry_msgs sensor_msgs std_msgs trajectory_msgs
             service_msgs type_description_interfaces)
  set(_target "${_dep}::${_dep}__rosidl_generator_py")
  if(TARGET ${_target})
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    set(_missing FALSE)
    foreach(_dir IN LISTS _dirs)
      if(NOT EXISTS "${_dir}")
        set(_missing TRUE)
      endif()
    endforeach()
    if(_missing)
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES
        "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
