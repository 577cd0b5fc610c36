cmake_minimum_required(VERSION 3.20)
project(psmeid_msgs NONE)
# C and C++ are needed by the generated typesupport libraries.
enable_language(C CXX)

if(NOT CMAKE_CXX_STANDARD)
  set(CMAKE_CXX_STANDARD 17)
endif()

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  msg/PlantSample.msg
  msg/PlantSampleBatch.msg
  msg/ReleaseCommand.msg
  msg/TriggerStatus.msg
  DEPENDENCIES builtin_interfaces std_msgs
)

ament_export_dependencies(rosidl_default_runtime)

# Workaround for the ROS-from-PyPI wheels: the exported CMake targets of their
# `*__rosidl_generator_py` libraries list include directories of the machine
# that built the wheels (e.g. /opt/python/cp311-cp311/include/python3.11),
# which do not exist here; CMake refuses such imported targets at generate time.
# Drop every non-existent absolute entry (generator expressions are kept) from
# INTERFACE_INCLUDE_DIRECTORIES of all imported targets known in this directory
# tree. Runs deferred, at the end of configuring this directory, so it also
# covers targets imported later (e.g. by ament_package()).
function(psmeid_prune_missing_include_dirs dir)
  get_property(_targets DIRECTORY "${dir}" PROPERTY IMPORTED_TARGETS)
  foreach(_tgt IN LISTS _targets)
    get_target_property(_incs ${_tgt} INTERFACE_INCLUDE_DIRECTORIES)
    if(NOT _incs)
      continue()
    endif()
    set(_kept "")
    set(_dropped "")
    foreach(_inc IN LISTS _incs)
      if(_inc MATCHES "\\$<" OR NOT IS_ABSOLUTE "${_inc}" OR EXISTS "${_inc}")
        list(APPEND _kept "${_inc}")
      else()
        list(APPEND _dropped "${_inc}")
      endif()
    endforeach()
    if(_dropped)
      message(STATUS "psmeid_msgs: dropping non-existent include dirs of ${_tgt}: ${_dropped}")
      set_property(TARGET ${_tgt} PROPERTY INTERFACE_INCLUDE_DIRECTORIES "${_kept}")
    endif()
  endforeach()
  get_property(_subdirs DIRECTORY "${dir}" PROPERTY SUBDIRECTORIES)
  foreach(_sub IN LISTS _subdirs)
    psmeid_prune_missing_include_dirs("${_sub}")
  endforeach()
endfunction()
cmake_language(DEFER DIRECTORY "${CMAKE_CURRENT_SOURCE_DIR}"
  CALL psmeid_prune_missing_include_dirs "${CMAKE_CURRENT_SOURCE_DIR}")

ament_package()
