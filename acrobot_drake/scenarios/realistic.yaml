# Everything at once: encoders one sample late with a Kalman filter (predictor
# form), one period of computation delay, a 4 N*m motor, a persistent bias on
# link 1, a push on link 2, and a link 2 10% heavier than the model.
# Units: rad, rad/s, s, N*m.
name: realistic
description: "all of it: late noisy encoders + LQE, computation delay, 4 N*m motor, bias, push, model error"
seed: 2
duration: 6.0
torque_limit: 4.0
computation_delay: true
sensors:
  counts_per_revolution: 4096
  noise_std: 0.001
  delay_steps: 1
estimator:
  enabled: true
  process_noise_std: [1.0e-06, 3.0e-04, 1.0e-06, 3.0e-04]
  measurement_noise_std: [1.1e-03, 1.1e-03]
  initial_estimate: [0.02, 0.0, 0.001, 0.0]
disturbances:
  bias_torque: [0.02, 0.0]
  pulses:
    - {link: 2, start: 2.5, duration: 0.05, torque: 2.0}
model_error:
  mass_scale: [1.0, 1.1]
  com_scale: [1.0, 1.0]
  inertia_scale: [1.0, 1.0]
