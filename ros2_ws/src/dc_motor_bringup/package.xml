<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>dc_motor_bringup</name>
  <version>0.1.0</version>
  <description>Bring-up and tools of the DC motor graph: the closed-loop bring-up and its rosbag2 recorder, the offline review, the recording player, identify, the launch file and the scenarios.</description>
  <maintainer email="maintainers@dc-motor-adaptive.dev">DC motor adaptive control maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>dc_motor_common</exec_depend>
  <exec_depend>dc_motor_sim</exec_depend>
  <exec_depend>algebraic_estimator</exec_depend>
  <exec_depend>adaptive_pd</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <!-- rosbags (pure-Python rosbag2 reader/writer) is a pip package with no rosdep key. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>dc_motor_testing</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
