<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dc_motor_sim</name>
  <version>0.1.0</version>
  <description>Simulated DC motor with an amplifier and an encoder (Mamani, Becedas, Feliu-Batlle), stepped in lock-step or in real time.</description>
  <maintainer email="maintainers@dc-motor-adaptive.dev">DC motor adaptive control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>dc_motor_common</exec_depend>
  <exec_depend>python3-numpy</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <test_depend>python3-yaml</test_depend>
  <test_depend>python3-scipy</test_depend>
  <test_depend>dc_motor_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
