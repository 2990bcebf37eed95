<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contibot_control</name>
  <version>0.1.0</version>
  <description>Controllers for the contibot continuum robot (PD, SMC, PD + fuzzy sliding-mode compensator, computed torque), the reference generator and a controller manager that swaps them at runtime.</description>
  <maintainer email="contibot@example.com">contibot developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>contibot_model</exec_depend>
  <exec_depend>contibot_msgs</exec_depend>
  <exec_depend>contibot_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
