"""ROS plumbing shared by the nodes and tools of the DC motor graph.

- :mod:`dc_motor_common.ros_common`: the QoS profiles every node agrees on, stamp
  conversions, quiet publishers and the ``/diagnostics`` status;
- :mod:`dc_motor_common.ros_main`: ``run_node``, the ``main()`` of every node executable;
- :mod:`dc_motor_common.node_parts`: what every node builds itself from: publishers without
  the default QoS-event handler, wall timers, the ``/diagnostics`` status, warn-once logging;
- :mod:`dc_motor_common.joint_io`: one joint out of a multi-joint JointState, and the command
  as a stamped JointState or as the Float64MultiArray of a forward_command_controller;
- :mod:`dc_motor_common.parameter_files`: ROS parameter files read as rcl reads them;
- :mod:`dc_motor_common.parameters`: the ROS parameters declared on the fields of the settings
  dataclasses (unit, range, read-only, description), without rclpy;
- :mod:`dc_motor_common.ros_parameters`: their descriptors, declaration on a node and
  validation of a change at run time;
- :mod:`dc_motor_common.hybrid_motion`: the exact step of the motor's friction model under a
  held drive (moving, stopping, sticking), the one the simulator steps the plant with and
  the estimator carries its model with (pure ``math``).

The package root imports nothing, so that a pure tool can use one module without rclpy.
"""
