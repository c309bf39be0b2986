# motor_sim with the motor of Table 1 of Mamani, Becedas and Feliu-Batlle, sampled at 1 kHz.
# Table 1 also lists k = 0.21 N m/V and n = 50; the model needs only A = k/(n J), B = nu/J and
# mu = Gamma_c/(n J). Units: rad, rad/s, V, s. Use with
#   --ros-args --params-file $(ros2 pkg prefix dc_motor_sim)/share/dc_motor_sim/config/motor_sim.yaml
# Doubles must be written with a decimal point: ROS rejects 1 for a double parameter.
/**:
  ros__parameters:
    A: 61.13             # rad/(s^2 V), Table 1
    B: 15.15             # 1/s, Table 1
    mu: 34.74            # rad/s^2, Table 1 (Coulomb friction)
    voltage_limit: 10.0  # V, the amplifier accepts [-10, 10] V (section 4)
    sample_time: 0.001   # s, 1 kHz
    mode: lockstep       # or realtime
    initial_position: 0.0  # rad, section 4: theta(0) = 0
    initial_velocity: 0.0  # rad/s, section 4: theta'(0) = 0
    encoder:
      counts_per_revolution: 0  # counts per motor revolution; 0 = no quantization
      gear_ratio: 50.0          # n, Table 1
      noise_std: 0.0            # rad; section 4 uses 1.0e-3 for the noisy case
      seed: 0
    command_timeout: 0.1  # s, real-time mode only; 0 disables
    duration: 0.0         # s; 0 = run until stopped
    joint_name: motor
    publish_clock: true
    publish_applied_voltage: true  # also on applied_voltage (the encoder carries it as effort)
    lockstep:
      wait_for_subscribers: 1
      resend_period: 0.5  # s
    realtime:                  # off the path of the loop in real time (lock-step: every sample)
      wait_for_subscribers: 0      # encoder subscriptions before sample 0; 0 = at once
      ground_truth_decimation: 10  # samples between ground_truth messages; 0 = none
      clock_decimation: 10         # samples between /clock messages; 0 = none
    plant:                     # departures from the paper's model; these values turn them off
      electrical_lag: 0.0      # s, L/R of the lag from voltage to torque
      command_delay: 0         # samples by which each command is applied late
      breakaway_ratio: 1.0     # breakaway (static) over Coulomb friction, >= 1
      friction_asymmetry: 0.0  # Coulomb friction mu (1 + value) forwards, mu (1 - value) back
      offset: 0.0              # rad/s^2, constant load torque over n J
    fault:
      encoder_frozen_from: .inf  # s; from then on the encoder repeats its last reading
      reversed_wiring: false     # true: a positive voltage turns the motor backwards
