<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dc_motor_testing</name>
  <version>0.1.0</version>
  <description>Test helpers of the DC motor graph (pytest fixtures for rclpy contexts, executors and nodes); the other packages declare it as a test dependency only.</description>
  <maintainer email="maintainers@dc-motor-adaptive.dev">DC motor adaptive control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>dc_motor_common</exec_depend>
  <exec_depend>python3-pytest</exec_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
