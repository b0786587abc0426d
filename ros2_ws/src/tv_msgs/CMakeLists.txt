cmake_minimum_required(VERSION 3.8)
project(tv_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/DriverInput.msg"
  "msg/VehicleState.msg"
  "msg/WheelTorques.msg"
  "msg/CgForces.msg"
  "msg/ControlWeights.msg"
  DEPENDENCIES std_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
