cmake_minimum_required(VERSION 3.16)
project(hp_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(std_msgs REQUIRED)
find_package(diagnostic_msgs REQUIRED)
find_package(action_msgs REQUIRED)

set(hp_msgs_interfaces
  "msg/StrutParams.msg"
  "msg/SuspensionParams.msg"
  "msg/RunSettings.msg"
  "msg/RoadExcitation.msg"
  "msg/RideState.msg"
  "msg/ConstraintResult.msg"
  "msg/RunMetrics.msg"
  "msg/OptimizerProgress.msg"
  "msg/StrutHealth.msg"
  "srv/SetSuspensionParams.srv"
  "srv/GetSuspensionParams.srv"
  "srv/EvaluateBatch.srv"
  "action/RunEpisode.action"
)

rosidl_generate_interfaces(${PROJECT_NAME}
  ${hp_msgs_interfaces}
  DEPENDENCIES builtin_interfaces std_msgs diagnostic_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
