"""ROS plumbing shared by the nodes and tools of the DC motor graph.

- :mod:`dc_motor_common.ros_common`: the QoS profiles every node agrees on, stamp
  conversions, quiet publishers, parameter descriptors and the ``/diagnostics`` status;
- :mod:`dc_motor_common.ros_main`: ``run_node``, the ``main()`` of every node executable;
- :mod:`dc_motor_common.parameter_files`: ROS parameter files read as rcl reads them.

The package root imports nothing, so that a pure tool can use one module without rclpy.
"""
