cmake_minimum_required(VERSION 3.8)
project(tf2_msgs)

# The standard tf2 interfaces, field for field and constant for constant, so that their
# type hashes equal the official package's (tests/test_tf2_msgs.py). scripts/build.sh
# builds this package only where the official one is not installed.
find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(builtin_interfaces REQUIRED)
find_package(geometry_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/TF2Error.msg"
  "msg/TFMessage.msg"
  "srv/FrameGraph.srv"
  "action/LookupTransform.action"
  DEPENDENCIES builtin_interfaces geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()
