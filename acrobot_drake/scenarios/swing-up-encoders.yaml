# The swing-up with output feedback: the swing-up scenario (hanging, |u| <= 5 N*m,
# 30 s) where the controllers see an extended Kalman filter's estimate built from
# the encoders scenario's two angle encoders (12 bits, 1 mrad noise, no velocity
# sensor). The steady-state filter, designed at the upright, mispredicts far from
# it (hanging, gravity acts the other way): with it the swing-up never hands off.
# The EKF predicts with the nonlinear model and runs the whole run: after the
# hand-off it tends to the steady-state filter (docs/swingup.md). Units: rad,
# rad/s, s, N*m; mass_scale_std is dimensionless.
name: swing-up-encoders
description: "swing-up from hanging at |u| <= 5 N*m with encoders and an extended Kalman filter"
x0: [3.16, 0.02, -0.03, 0.0]
duration: 30.0
torque_limit: 5.0
seed: 1
controllers: [swingup_lqr, swingup_mpc]
controller_configs:
  swingup_lqr: !SwingUpConfig {target: lqr}
  swingup_mpc: !SwingUpConfig {target: mpc}
sensors:
  counts_per_revolution: 4096   # delta = 2 pi / 4096 = 1.53 mrad
  noise_std: 0.001              # rad
  delay_steps: 0
estimator:
  enabled: true
  kind: ekf
  # The encoders scenario's noise model: per-period process noise std (rad,
  # rad/s), and sqrt(noise_std^2 + delta^2 / 12) = 1.09e-3 rad, rounded up.
  process_noise_std: [1.0e-06, 3.0e-04, 1.0e-06, 3.0e-04]
  measurement_noise_std: [1.1e-03, 1.1e-03]
  # Hanging at rest, before any reading; its error std, rad and rad/s (the
  # swing-up Monte Carlo perturbs each coordinate of the start by 0.05).
  initial_estimate: [3.14159, 0.0, 0.0, 0.0]
  initial_std: [0.05, 0.05, 0.05, 0.05]
  # The filter allows for each link's mass (and central inertia) being off the
  # URDF's by 10% (prior std) and estimates the two mass scales as states of its
  # own, a random walk of 1e-4 per period (docs/swingup.md).
  mass_scale_std: [0.1, 0.1]
  estimate_masses: true
  mass_walk_std: 1.0e-4
