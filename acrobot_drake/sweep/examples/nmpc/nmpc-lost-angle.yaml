# Does the 1 rad lost angle cut off NMPC recoveries that swing further? The default grid at
# 3 N*m with runs lost only past 3 rad (docs/nmpc.md: the same 99 cells).
name: nmpc-lost-angle
description: "the default slice at 3 N*m, nmpc, lost only past 3 rad"
base: torque-limited
duration: 5.0
controllers: [nmpc]
torque_limits: [3.0]
lost_angle: 3.0
