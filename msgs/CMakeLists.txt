cmake_minimum_required(VERSION 3.16)
project(pe_hybrid_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/HybridTrajectory.msg"
  "msg/MotorCommand.msg"
  "msg/PamState.msg"
  "msg/PressureCommand.msg"
  "srv/PlanTrajectory.srv"
  "action/ExecuteTask.action"
  DEPENDENCIES std_msgs action_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
