# Scenario "noisy" of section 4 of Mamani, Becedas and Feliu-Batlle: as paper_noise_free,
# with zero-mean Gaussian noise of standard deviation 1e-3 rad on the measured position
# (seeded: reproducible bit for bit). The paper switches at t = 0.4 s.
# Overlay on the packages' config YAMLs (see paper_noise_free.yaml). Doubles need a decimal
# point.
/**/motor_sim:
  ros__parameters:
    encoder:
      counts_per_revolution: 0  # no quantization
      noise_std: 1.0e-3         # rad, section 4
      seed: 1
