# Does the NMPC's larger region survive a one-period computation delay and a 10-20% error in
# link 2's mass? 17 starts at 3 N*m: 8 from the default slice where the NMPC balances and
# clipped LQR falls (docs/nmpc.md, the default sweep's grid cells) and the 9 band starts of
# noise.yaml (every controller balances there nominally). Each value is one run per start and
# controller; runs off the nominal loop do not stop inside proven sets (they run to the end or
# until lost). The encoders + Kalman filter axis needs the estimator, so it is the companion
# spec nmpc-robustness-encoders.yaml.
name: nmpc-robustness
description: "P(balanced) of lqr, mpc, nmpc at 3 N*m against a one-period delay and link 2's mass error"
base: torque-limited
duration: 5.0
controllers: [lqr, mpc, nmpc]
torque_limits: [3.0]
grids: []
robustness:
  - name: delay
    field: computation_delay
    values: [0, 1]
    x0: &starts
      # nmpc balances, lqr falls (default grid, 3 N*m)
      - [-0.200, 0.0, 0.4800, 0.0]
      - [-0.150, 0.0, 0.2850, 0.0]
      - [-0.100, 0.0, 0.2700, 0.0]
      - [-0.050, 0.0, 0.0550, 0.0]
      - [0.000, 0.0, -0.0600, 0.0]
      - [0.000, 0.0, 0.0600, 0.0]
      - [0.075, 0.0, -0.2125, 0.0]
      - [0.150, 0.0, -0.2850, 0.0]
      # the band q2 = -2.3 q1 (all balance nominally)
      - [-0.120, 0.0, 0.276, 0.0]
      - [-0.090, 0.0, 0.207, 0.0]
      - [-0.060, 0.0, 0.138, 0.0]
      - [-0.030, 0.0, 0.069, 0.0]
      - [0.000, 0.0, 0.000, 0.0]
      - [0.030, 0.0, -0.069, 0.0]
      - [0.060, 0.0, -0.138, 0.0]
      - [0.090, 0.0, -0.207, 0.0]
      - [0.120, 0.0, -0.276, 0.0]
  - name: link2-mass
    field: model_error.mass_scale[2]
    values: [0.8, 0.9, 1.1, 1.2]
    x0: *starts
