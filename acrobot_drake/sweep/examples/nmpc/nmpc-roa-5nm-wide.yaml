# The default slice (same plane, shear and 0.025 x 0.02 rad cells) widened until no balanced
# cell touches its edge at 5 N*m: the default 21 x 9 grid is full for the NMPC there (docs/nmpc.md).
name: nmpc-roa-5nm-wide
description: "lqr and nmpc at 5 N*m on the default slice widened to q1 +-0.45, offset +-0.16 rad"
base: torque-limited
duration: 5.0
controllers: [lqr, nmpc]
torque_limits: [5.0]
grids:
  - axes: [q1, q2]
    min: [-0.45, -0.16]
    max: [0.45, 0.16]
    num: [37, 17]
    shear: -2.3
