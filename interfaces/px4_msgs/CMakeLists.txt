cmake_minimum_required(VERSION 3.8)
project(px4_msgs)

# A subset of PX4/px4_msgs (branch release/1.15): only the messages px4_bridge uses, so
# that the build takes seconds instead of the whole package's minutes.  The .msg files are
# the upstream definitions, byte for byte (see README.md for the commit).

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)

# Same work-around as interfaces/uavbc_interfaces: the ROS 2 message wheels on PyPI export
# include directories of the machine that built them; drop the ones that do not exist.
function(px4_msgs_drop_missing_include_dirs)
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
px4_msgs_drop_missing_include_dirs(builtin_interfaces)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/OffboardControlMode.msg"
  "msg/TrajectorySetpoint.msg"
  "msg/VehicleLocalPosition.msg"
  DEPENDENCIES builtin_interfaces
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
