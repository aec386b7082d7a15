# Radius of the balancing region along rays from upright at 3 and 5 N*m, clipped LQR against the
# NMPC: the two directions of the band q2 ~ -2.3 q1 and a fan of 12 in the (q1, q2) plane (zero
# speeds), bisection to 0.8 / 1024 = 0.00078 (the norm of the mixed rad vector).
name: nmpc-rays
description: "ROA radius along rays from upright at 3 and 5 N*m, lqr and nmpc"
base: torque-limited
duration: 5.0
controllers: [lqr, nmpc]
torque_limits: [3.0, 5.0]
grids: []
rays:
  - name: band-and-fan
    directions:
      - [1.0, 0.0, -2.3, 0.0]
      - [-1.0, 0.0, 2.3, 0.0]
    fan_axes: [q1, q2]
    fan_num: 12
    method: bisection
    max_radius: 0.8
    bisection_steps: 10
