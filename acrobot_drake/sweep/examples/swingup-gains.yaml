# Swing-up gain map: P(balanced within 30 s) over seeded starts near hanging, for energy gain k_e x PFL
# stiffness k_p (4 x 4 swingup instances of the base scenario acrobot_drake/swingup/gains-base.yaml, a path
# from the repository's root: run from there) x torque limit 3, 5, 6 N*m: 16 x 3 x 15 = 720 runs of 30 s.
# The starts: 15 uniform random states in [pi, 0, 0, 0] +- 0.0866 per coordinate (std 0.05, as the Monte
# Carlo's Gaussian starts), seed 2026, the same for every gain set and limit. lost_angle .inf: a swing-up
# starts past any lost angle; a run stops early only inside the set proven invariant for the swingup kind
# (the hand-off set: balanced). Figure: python -m acrobot_drake.swingup.gainmap results/swingup-gains
name: swingup-gains
description: "swing-up P(balanced within 30 s): energy gain x PFL stiffness x torque limit, 15 seeded starts"
base: acrobot_drake/swingup/gains-base.yaml
duration: 30.0
controllers: [ke0p5_kp2, ke0p5_kp3p77, ke0p5_kp8, ke0p5_kp16, ke1p14_kp2, ke1p14_kp3p77, ke1p14_kp8, ke1p14_kp16, ke2p5_kp2, ke2p5_kp3p77, ke2p5_kp8, ke2p5_kp16, ke5_kp2, ke5_kp3p77, ke5_kp8, ke5_kp16]
torque_limits: [3.0, 5.0, 6.0]
grids: []
samples:
  - name: hanging
    num: 15
    low: [3.0550, -0.0866, -0.0866, -0.0866]
    high: [3.2282, 0.0866, 0.0866, 0.0866]
    seed: 2026
lost_angle: .inf
