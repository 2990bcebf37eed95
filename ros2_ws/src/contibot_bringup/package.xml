<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contibot_bringup</name>
  <version>0.1.0</version>
  <description>Starting and supervising a contibot graph (scripts/launch.sh): every node, readiness, supervision, clean stop.</description>
  <maintainer email="contibot@example.com">contibot developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>contibot_model</exec_depend>
  <exec_depend>contibot_msgs</exec_depend>
  <exec_depend>contibot_common</exec_depend>
  <exec_depend>contibot_sim</exec_depend>
  <exec_depend>contibot_control</exec_depend>
  <exec_depend>contibot_bag</exec_depend>
  <exec_depend>contibot_viz</exec_depend>
  <exec_depend>python3-yaml</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
