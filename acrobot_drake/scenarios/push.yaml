# Balanced at the upright, the acrobot is pushed: a 0.1 s, 3 N*m torque pulse on
# link 1 (the unactuated shoulder side) at t = 1 s, with a 4 N*m motor.
# Units: rad, rad/s, s, N*m.
name: push
description: "a 0.1 s, 3 N*m push on link 1 at t = 1 s with a 4 N*m motor: MPC recovers, clipped LQR falls"
x0: [0.0, 0.0, 0.0, 0.0]
duration: 6.0
torque_limit: 4.0
disturbances:
  pulses:
    - {link: 1, start: 1.0, duration: 0.1, torque: 3.0}
