# Scenario "quantized": as paper_noise_free, with an incremental encoder of 2000 counts per
# revolution on the motor shaft behind the gear n = 50 of Table 1, i.e. a resolution of
# 2 pi / (2000 * 50) = 6.3e-5 rad at the output, and no noise. Not in the paper; it shows
# what the identifier does with a real encoder's staircase instead of white noise.
# Overlay on the packages' config YAMLs (see paper_noise_free.yaml). Doubles need a decimal
# point.
/**/motor_sim:
  ros__parameters:
    encoder:
      counts_per_revolution: 2000  # counts per motor revolution
      gear_ratio: 50.0             # n, Table 1
      noise_std: 0.0               # rad
