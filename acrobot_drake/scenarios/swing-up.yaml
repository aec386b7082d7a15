# Swing-up from hanging with a 5 N*m motor: the swingup controller pumps energy
# (energy shaping + collocated PFL, the shipped gains, an energy target adapted
# from its passes near the top and an uncertified clipped-LQR capture that only
# steers toward the hand-off set) and hands off to a
# balancing controller only inside the clipped LQR's SOS-certified set, which is
# proven invariant for both targets (docs/swingup.md). x0 is hanging down
# (q1 = pi) with a small perturbation. Units: rad, rad/s, s, N*m.
name: swing-up
description: "swing-up from hanging at |u| <= 5 N*m, hand-off to lqr or mpc inside the certified set"
x0: [3.16, 0.02, -0.03, 0.0]
duration: 30.0
torque_limit: 5.0
controllers: [swingup_lqr, swingup_mpc]
controller_configs:
  swingup_lqr: !SwingUpConfig {target: lqr}
  swingup_mpc: !SwingUpConfig {target: mpc}
