<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>contibot_model</name>
  <version>0.1.0</version>
  <description>The continuum robot's model, free of ROS: three-module Lagrangian dynamics, integrators, compiled kernels (numba, optional), the stepping plant, disturbance and actuator models, joint and force names.</description>
  <maintainer email="contibot@example.com">contibot developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
