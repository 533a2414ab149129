# The registry's ROS wheels export their *__rosidl_generator_py targets with the include
# folders of the machine that built them (/opt/python/cp311-cp311/...), which CMake refuses
# at generation time. Included from an interface package's CMakeLists.txt (or given as
# -DCMAKE_PROJECT_INCLUDE=...), this file schedules a pass at the end of the package's
# configuration: every imported *__rosidl_generator_py target that names a folder that does
# not exist here gets this Python's and NumPy's headers instead. On a native ROS install
# every folder exists and nothing changes.
cmake_minimum_required(VERSION 3.21)  # the IMPORTED_TARGETS directory property

function(_ros_wheels_point_python_targets_at_local_headers)
  get_directory_property(_targets DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}" IMPORTED_TARGETS)
  foreach(_target IN LISTS _targets)
    if(NOT _target MATCHES "__rosidl_generator_py$")
      continue()
    endif()
    get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
    set(_missing FALSE)
    foreach(_dir IN LISTS _dirs)
      if(NOT EXISTS "${_dir}")
        set(_missing TRUE)
      endif()
    endforeach()
    if(_missing)
      if(NOT Python3_NumPy_INCLUDE_DIRS)
        find_package(Python3 REQUIRED COMPONENTS Interpreter Development.Module NumPy)
      endif()
      set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES
        "${Python3_INCLUDE_DIRS};${Python3_NumPy_INCLUDE_DIRS}")
    endif()
  endforeach()
endfunction()

cmake_language(DEFER DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
  CALL _ros_wheels_point_python_targets_at_local_headers)
