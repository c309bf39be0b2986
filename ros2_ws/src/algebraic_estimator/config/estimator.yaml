# estimator for the paper's 1 kHz encoder (Mamani, Becedas and Feliu-Batlle), with the
# paper's arbitrary initial model A0 = B0 = 1. Units: rad, rad/s, V, s. Use with
#   --ros-args --params-file $(ros2 pkg prefix algebraic_estimator)/share/algebraic_estimator/config/estimator.yaml
# Every field of EstimatorSettings is a read-only parameter of the same name (its docstring,
# and each parameter's description, explain them); the ones not set here keep the core's
# defaults. A change needs a restart of the node: the ~/restart service only restarts
# identification with the same settings.
# Doubles must be written with a decimal point: ROS rejects 1 for a double parameter.
/**:
  ros__parameters:
    sample_time: 0.0         # s; 0: from the samples' stamps (set: checked against them)
    A0: 1.0                  # rad/(s^2 V), the paper's arbitrary initial gain
    B0: 1.0                  # 1/s, the paper's arbitrary initial viscous coefficient
    state_method: algebraic  # or numerical (the paper's backward differences, for comparison)
    time_restart_threshold: 0.01  # s; a sample this much older restarts identification
    # The node's own parameters.
    pairing_horizon: 50      # samples; a half-sample unpaired this long is discarded
    ready_warn_time: 1.0     # s of sample time without ready before /diagnostics warns
