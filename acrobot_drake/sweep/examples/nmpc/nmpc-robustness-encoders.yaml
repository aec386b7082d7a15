# The companion of nmpc-robustness.yaml on the `encoders` scenario: 12-bit angle encoders and the
# steady-state Kalman filter designed for 1.1 mrad (no velocity sensor); the controllers see its
# estimate, which starts at each run's angles with zero speeds. Noise 0 (quantisation only) and
# the scenario's 1 mrad. The same 17 starts at 3 N*m.
name: nmpc-robustness-encoders
description: "P(balanced) of lqr, mpc, nmpc at 3 N*m with encoders and a Kalman filter"
base: encoders
duration: 5.0
controllers: [lqr, mpc, nmpc]
torque_limits: [3.0]
grids: []
robustness:
  - name: encoders
    field: sensors.noise_std
    values: [0.0, 0.001]
    x0:
      # nmpc balances, lqr falls (default grid, 3 N*m, full state)
      - [-0.200, 0.0, 0.4800, 0.0]
      - [-0.150, 0.0, 0.2850, 0.0]
      - [-0.100, 0.0, 0.2700, 0.0]
      - [-0.050, 0.0, 0.0550, 0.0]
      - [0.000, 0.0, -0.0600, 0.0]
      - [0.000, 0.0, 0.0600, 0.0]
      - [0.075, 0.0, -0.2125, 0.0]
      - [0.150, 0.0, -0.2850, 0.0]
      # the band q2 = -2.3 q1
      - [-0.120, 0.0, 0.276, 0.0]
      - [-0.090, 0.0, 0.207, 0.0]
      - [-0.060, 0.0, 0.138, 0.0]
      - [-0.030, 0.0, 0.069, 0.0]
      - [0.000, 0.0, 0.000, 0.0]
      - [0.030, 0.0, -0.069, 0.0]
      - [0.060, 0.0, -0.138, 0.0]
      - [0.090, 0.0, -0.207, 0.0]
      - [0.120, 0.0, -0.276, 0.0]
