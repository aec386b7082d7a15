# Sampled ROA volume share in 4-D: 400 uniform random initial states in a box
# around upright, the same states for each controller and limit.
name: samples-4d
description: "sampled 4-D ROA volume share, lqr and mpc at 3 and 5 N*m"
base: torque-limited
duration: 5.0
controllers: [lqr, mpc]
torque_limits: [3.0, 5.0]
grids: []
samples:
  - num: 400
    low: [-0.15, -0.5, -0.35, -0.5]
    high: [0.15, 0.5, 0.35, 0.5]
    seed: 0
