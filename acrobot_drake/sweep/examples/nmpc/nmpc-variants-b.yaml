# Coarse (0.05 x 0.02 rad cells) and wider than the default grid: which NMPC configuration balances
# from more of the slice (docs/nmpc.md). Run from the repository root.
name: nmpc-variants-b
description: "NMPC variants on a coarse wide grid of the default slice at 3 N*m"
base: acrobot_drake/sweep/examples/nmpc/nmpc-variants-scenario.yaml
duration: 5.0
controllers: [r01, r10, sqp2, n30, t10]
torque_limits: [3.0]
grids:
  - axes: [q1, q2]
    min: [-0.3, -0.1]
    max: [0.3, 0.1]
    num: [13, 11]
    shear: -2.3
