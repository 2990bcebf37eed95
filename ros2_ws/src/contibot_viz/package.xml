<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contibot_viz</name>
  <version>0.1.0</version>
  <description>Seeing the arm: ROS-free arm geometry, arm_markers node, Foxglove bridge with a browser control panel, and animations from bags.</description>
  <maintainer email="contibot@example.com">contibot developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>contibot_model</exec_depend>
  <exec_depend>contibot_msgs</exec_depend>
  <exec_depend>contibot_common</exec_depend>
  <exec_depend>contibot_bag</exec_depend>
  <exec_depend>contibot_control</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- animate: GIFs through Pillow; MP4s through the ffmpeg of the imageio-ffmpeg wheel
       (requirements.txt; no rosdep key), only when an .mp4 is asked for -->
  <exec_depend>python3-pil</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
