cmake_minimum_required(VERSION 3.8)
project(uavbc_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

# The ROS 2 message wheels on PyPI export the include directories of the machine that
# built them (for example /opt/python/cp311-cp311/include/python3.11) in their
# *__rosidl_generator_py targets, and CMake refuses to link against an imported target
# with a non-existent include directory.  Drop such directories; the Python and NumPy
# include directories of this build come from find_package(Python3) in the generator.
# On a regular ROS 2 installation every directory exists and nothing changes.
function(uavbc_drop_missing_include_dirs)
  foreach(pkg IN LISTS ARGN)
    set(target "${pkg}::${pkg}__rosidl_generator_py")
    if(TARGET ${target})
      get_target_property(dirs ${target} INTERFACE_INCLUDE_DIRECTORIES)
      if(dirs)
        set(kept "")
        foreach(dir IN LISTS dirs)
          if(EXISTS "${dir}" OR dir MATCHES "^\\$<")
            list(APPEND kept "${dir}")
          endif()
        endforeach()
        set_target_properties(${target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${kept}")
      endif()
    endif()
  endforeach()
endfunction()
find_package(builtin_interfaces REQUIRED)
find_package(action_msgs REQUIRED)
find_package(unique_identifier_msgs REQUIRED)
uavbc_drop_missing_include_dirs(std_msgs builtin_interfaces action_msgs unique_identifier_msgs
  service_msgs)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/Float64Stamped.msg"
  "msg/BackscatterCommand.msg"
  "msg/Schedule.msg"
  "action/Replan.action"
  DEPENDENCIES std_msgs builtin_interfaces action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
