# Scenario "noise-free" of section 4 of Mamani, Becedas and Feliu-Batlle: the motor of
# Table 1 at 1 kHz with an ideal encoder, the estimator from A0 = B0 = 1 and the adaptive PD
# tracking the Bezier reference from 0.2 rad to 1.2 rad in 1 s. The paper switches to the
# identified gains at t = 0.02 s.
# An overlay on the packages' config YAMLs: the bring-up (python -m dc_motor_bringup.bringup
# --scenario paper_noise_free) and closed_loop.launch.py pass each node its package's
# config/<node>.yaml first and this file second. Sections: /**/motor_sim, /**/estimator,
# /**/controller, or /** for all three. Doubles need a decimal point.
/**/motor_sim:
  ros__parameters:
    encoder:
      counts_per_revolution: 0  # no quantization
      noise_std: 0.0            # rad
