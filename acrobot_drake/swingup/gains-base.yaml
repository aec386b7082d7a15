# The base scenario of the swing-up gain map (acrobot_drake/sweep/examples/swingup-gains.yaml, which names this file): the shipped
# swing-up scenario with one swingup instance (target lqr) per gain set, energy gain k_e x PFL stiffness k_p
# (hanging; the stiffness at the top, top_kp, and every other gain are the shipped ones). Instance names:
# ke<k_e>_kp<k_p>, "p" for the decimal point. The shipped gains are ke1p14_kp3p77. Units: rad, rad/s, s, N*m.
name: swing-up-gains
description: "swing-up from hanging, one swingup_lqr instance per (energy gain, PFL stiffness)"
x0: [3.16, 0.02, -0.03, 0.0]
duration: 30.0
torque_limit: 5.0
controllers: [ke0p5_kp2, ke0p5_kp3p77, ke0p5_kp8, ke0p5_kp16, ke1p14_kp2, ke1p14_kp3p77, ke1p14_kp8, ke1p14_kp16, ke2p5_kp2, ke2p5_kp3p77, ke2p5_kp8, ke2p5_kp16, ke5_kp2, ke5_kp3p77, ke5_kp8, ke5_kp16]
controller_configs:
  ke0p5_kp2: !SwingUpConfig {energy_gain: 0.5, kp: 2.0}
  ke0p5_kp3p77: !SwingUpConfig {energy_gain: 0.5, kp: 3.77}
  ke0p5_kp8: !SwingUpConfig {energy_gain: 0.5, kp: 8.0}
  ke0p5_kp16: !SwingUpConfig {energy_gain: 0.5, kp: 16.0}
  ke1p14_kp2: !SwingUpConfig {energy_gain: 1.14, kp: 2.0}
  ke1p14_kp3p77: !SwingUpConfig {energy_gain: 1.14, kp: 3.77}
  ke1p14_kp8: !SwingUpConfig {energy_gain: 1.14, kp: 8.0}
  ke1p14_kp16: !SwingUpConfig {energy_gain: 1.14, kp: 16.0}
  ke2p5_kp2: !SwingUpConfig {energy_gain: 2.5, kp: 2.0}
  ke2p5_kp3p77: !SwingUpConfig {energy_gain: 2.5, kp: 3.77}
  ke2p5_kp8: !SwingUpConfig {energy_gain: 2.5, kp: 8.0}
  ke2p5_kp16: !SwingUpConfig {energy_gain: 2.5, kp: 16.0}
  ke5_kp2: !SwingUpConfig {energy_gain: 5.0, kp: 2.0}
  ke5_kp3p77: !SwingUpConfig {energy_gain: 5.0, kp: 3.77}
  ke5_kp8: !SwingUpConfig {energy_gain: 5.0, kp: 8.0}
  ke5_kp16: !SwingUpConfig {energy_gain: 5.0, kp: 16.0}
