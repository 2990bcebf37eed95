"""ROS 2 glue shared by the contibot nodes: validated parameters (params is ROS-free), message
conversions, node spinning, diagnostics, the ros_cli tool."""
