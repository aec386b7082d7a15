# The default slice at 3 N*m (default grid) in a loop with a one-period computation delay:
# clipped LQR, the NMPC, and the NMPC that compensates the delay (docs/nmpc.md).
name: nmpc-roa-delay
description: "ROA on the default slice at 3 N*m with a one-period delay: lqr, nmpc, nmpc_delay"
base: acrobot_drake/sweep/examples/nmpc/nmpc-delayed-loop-scenario.yaml
duration: 5.0
controllers: [lqr, nmpc, nmpc_delay]
torque_limits: [3.0]
