# Success probability against encoder noise (a Kalman filter on two angle
# encoders, 12-bit): 9 initial states along the band q2 = -2.3 q1 where clipped
# LQR balances at 3 N*m, each noise level, lqr and mpc. Same seed for every level.
name: noise
description: "P(balanced) against encoder noise at 3 N*m, 9 states along the band q2 = -2.3 q1"
base: encoders
duration: 5.0
controllers: [lqr, mpc]
torque_limits: [3.0]
grids: []
robustness:
  - field: sensors.noise_std
    values: [0.0, 0.001, 0.003, 0.01, 0.03]
    x0:
      - [-0.120, 0.0, 0.276, 0.0]
      - [-0.090, 0.0, 0.207, 0.0]
      - [-0.060, 0.0, 0.138, 0.0]
      - [-0.030, 0.0, 0.069, 0.0]
      - [0.000, 0.0, 0.000, 0.0]
      - [0.030, 0.0, -0.069, 0.0]
      - [0.060, 0.0, -0.138, 0.0]
      - [0.090, 0.0, -0.207, 0.0]
      - [0.120, 0.0, -0.276, 0.0]
