cmake_minimum_required(VERSION 3.16)
project(ciscvx_interfaces)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(trajectory_msgs REQUIRED)
find_package(sensor_msgs REQUIRED)
find_package(diagnostic_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/ErrorCode.msg"
  "msg/Terrain.msg"
  "msg/GoalState.msg"
  "msg/SolveStats.msg"
  "msg/Verification.msg"
  "msg/Plan.msg"
  "msg/TrackingState.msg"
  "srv/GetRobotInfo.srv"
  "action/PlanTrajectory.action"
  DEPENDENCIES std_msgs builtin_interfaces trajectory_msgs sensor_msgs diagnostic_msgs
    action_msgs
)

# Workaround for the ROS 2 Jazzy wheels on PyPI (only applies when building against them; a
# real apt/colcon install has no /opt/python paths and this block changes nothing there).
# The wheels' exported `<pkg>__rosidl_generator_py` targets carry the include paths of the
# machine that built the wheels (/opt/python/cp311-cp311/include/python3.11 and its numpy
# headers). CMake refuses imported targets whose include paths do not exist, so we replace those
# entries with this machine's Python and NumPy include directories.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
foreach(dep std_msgs builtin_interfaces trajectory_msgs sensor_msgs diagnostic_msgs action_msgs
    geometry_msgs unique_identifier_msgs service_msgs)
  set(tgt "${dep}::${dep}__rosidl_generator_py")
  if(TARGET ${tgt})
    get_target_property(incs ${tgt} INTERFACE_INCLUDE_DIRECTORIES)
    if(incs)
      list(FILTER incs EXCLUDE REGEX "^/opt/python/")
      list(APPEND incs ${Python3_INCLUDE_DIRS} ${Python3_NumPy_INCLUDE_DIRS})
      list(REMOVE_DUPLICATES incs)
      set_target_properties(${tgt} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${incs}")
    endif()
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()
