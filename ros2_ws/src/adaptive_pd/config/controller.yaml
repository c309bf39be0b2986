# controller with the values of Mamani, Becedas and Feliu-Batlle (section 4): initial model
# A0 = B0 = 1, double pole at -a with a = 10 1/s (the paper does not print a; see
# AdaptivePDParameters), Bezier reference from 0.2 rad to 1.2 rad over 1 s starting at t = 0.
# Units: rad, rad/s, V, s. Use with
#   --ros-args --params-file $(ros2 pkg prefix adaptive_pd)/share/adaptive_pd/config/controller.yaml
# Every field of AdaptivePDParameters is a read-only parameter of the same name; those not
# set here (the compensation bands, the velocity noise budget, kp_budget_power,
# position_source, refine_tolerance, chatter_samples) keep the core's defaults.
# Doubles must be written with a decimal point: ROS rejects 1 for a double parameter.
/**:
  ros__parameters:
    a: 10.0              # 1/s, closed-loop double pole at -a (eqs. 44-46)
    A0: 1.0              # rad/(V s^2), initial model gain (paper)
    B0: 1.0              # 1/s, initial model viscous coefficient (paper)
    voltage_limit: 10.0  # V, the amplifier accepts [-10, 10] V (section 4)
    compensation: true   # Coulomb compensation once identified (switch s1, Fig. 2)
    reference:
      start: 0.2         # rad, the paper's 0.2 rad offset (the motor starts at 0 rad)
      end: 1.2           # rad
      start_time: 0.0    # s
      duration: 1.0      # s
    estimate_timeout: 0.05        # s of wall time; may change at run time
    time_restart_threshold: 0.01  # s; an encoder stamp this much older restarts the controller
    joint_name: motor
    command_type: JointState      # or Float64MultiArray for a forward_command_controller
    state_decimation: 1           # samples between ~/state messages; 0 = none (real time: 10)
