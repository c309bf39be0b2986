# estimator for a real drive: the EMPS axis (a DC motor on a ball screw, 1 kHz, position in m,
# command in V; the recordings are in the repository's data/emps). Units: m, m/s, V, s. Give it to `./scripts/identify ... --params-file` and to the
# estimator node fed with a converted recording (`ros2 run dc_motor_bringup player BAG`):
#   --ros-args --params-file $(ros2 pkg prefix algebraic_estimator)/share/algebraic_estimator/config/emps.yaml
# What differs from estimator.yaml (the simulated motor), and why (README, "A real drive"):
/**:
  ros__parameters:
    sample_time: 0.001       # s, 1 kHz
    A0: 1.0                  # m/(s^2 V), arbitrary
    B0: 1.0                  # 1/s, arbitrary
    # A real drive has a constant offset force besides Coulomb friction (EMPS: about 15 % of
    # it): theta'' + B theta' + mu sign(theta') + c = A V.
    friction_offset: true
    # Unmodelled dynamics exceed the 50 nm encoder's noise by about 1e4 in the rows' misfit:
    # use every window and scale the deviations by the pooled misfit, instead of rejecting
    # each window as a model violation.
    misfit_policy: scale
    # Windows of at most 1 s of one direction of motion. Shorter windows weigh the fast,
    # unmodelled dynamics more (0.5 s: B 16 % high); 2 s windows weigh the few longest
    # strokes more (B 5.5 % low on DATA_EMPS). Measured in README, "A real drive".
    max_window: 1.0
    # 1 % predicted deviation with the misfit-scaled noise (the 0.25 % of the simulated
    # motor assumes the model explains the data to the encoder noise).
    ready_rel_std: 0.01
    # Identification for its own sake: B's deviation relative to B itself (the default 10
    # 1/s judges it against the closed loop's pole; the EMPS drive's B is about 2 1/s).
    viscous_scale: 0.1
    time_restart_threshold: 0.01  # s
    pairing_horizon: 50      # samples
    ready_warn_time: 5.0     # s of sample time without ready before /diagnostics warns
