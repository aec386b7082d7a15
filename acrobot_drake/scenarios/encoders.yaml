# Output feedback: the controllers see a steady-state Kalman filter's estimate
# built from two noisy, quantised joint-angle encoders (no velocity sensor).
# Otherwise the paper's experiment. Units: rad, rad/s, s.
name: encoders
description: "LQG: 12-bit angle encoders with 1 mrad noise, velocities estimated by a Kalman filter"
seed: 1
sensors:
  counts_per_revolution: 4096   # delta = 2 pi / 4096 = 1.53 mrad
  noise_std: 0.001              # rad
  delay_steps: 0
estimator:
  enabled: true
  # Per-step process noise std, public order (rad, rad/s): small, the model is good.
  process_noise_std: [1.0e-06, 3.0e-04, 1.0e-06, 3.0e-04]
  # sqrt(noise_std^2 + delta^2 / 12) = 1.09e-3 rad, rounded up.
  measurement_noise_std: [1.1e-03, 1.1e-03]
  # The angles are read once before the start; the velocities are unknown (0).
  initial_estimate: [0.02, 0.0, 0.001, 0.0]
