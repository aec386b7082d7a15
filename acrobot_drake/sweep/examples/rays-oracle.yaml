# The rays of rays-vs-limit.yaml (the band's two directions and a fan of 12 in
# the (q1, q2) plane at zero speed) at 3 and 5 N*m, bisected finer (0.8 / 2^10 =
# 7.8e-4) for comparing lqr and nmpc with the trajectory-optimisation oracle
# (python -m acrobot_drake.nmpc.oracle --rays this-file; docs/oracle.md).
name: rays-oracle
description: "ROA radius along rays at 3 and 5 N*m, bisected to 7.8e-4, lqr and nmpc against the oracle"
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
