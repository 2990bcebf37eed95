<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contibot_analysis</name>
  <version>0.1.0</version>
  <description>Offline analysis of contibot runs: metrics, bag comparison and report, the batched robustness sweep.</description>
  <maintainer email="contibot@example.com">contibot developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>contibot_model</exec_depend>
  <exec_depend>contibot_bag</exec_depend>
  <exec_depend>contibot_common</exec_depend>
  <exec_depend>contibot_control</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>

  <test_depend>contibot_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
