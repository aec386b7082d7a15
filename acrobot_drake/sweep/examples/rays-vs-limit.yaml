# Radius of the region of attraction along rays from upright, against the motor
# limit: 12 directions in the (q1, q2) plane (zero speeds) plus two along the
# band q2 ~ -2.3 q1, bisection to 1/64 of 0.8 (rad), for lqr and mpc.
# Today (no early stop) a fallen mpc run costs ~14 s: this spec is for a
# cluster (--scheduler) or for after the loop stops lost runs early.
name: rays-vs-limit
description: "ROA radius along rays from upright against the torque limit, lqr and mpc"
base: torque-limited
duration: 5.0
controllers: [lqr, mpc]
torque_limits: [2.0, 3.0, 4.0, 5.0, .inf]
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
    bisection_steps: 6
