# The paper's experiment (its section 4), on the Spong parameters.
# Units: x0 in [rad, rad/s, rad, rad/s] (public order q1, q1dot, q2, q2dot),
# dt and duration in s, torque_limit in N*m, R and W in 1/(N*m)^2.
name: paper
description: "the paper's experiment: full state feedback, no torque limit, no noise"
x0: [0.02, 0.0, 0.001, 0.01]
dt: 0.01
duration: 5.0
# Drake's acrobot LQR weights diag(10, 10, 1, 1) in Drake's order, here in the
# public order: angles weighted 10, velocities 1.
Q:
  - [10.0, 0.0, 0.0, 0.0]
  - [0.0, 1.0, 0.0, 0.0]
  - [0.0, 0.0, 10.0, 0.0]
  - [0.0, 0.0, 0.0, 1.0]
R: 1.0
# The paper states no torque limit.
torque_limit: .inf
controllers: [lqr, mpc, mpc_paper]
# Dormand-Prince 5(4) at 1e-11: on this problem faster than Drake's default
# Runge-Kutta 3 at 1e-8 and closer to a converged reference (docs/architecture.md).
integrator: runge_kutta5
integrator_accuracy: 1.0e-11
# Each controller instance's settings, its kind as the YAML tag (a name not
# listed here runs its kind's defaults; see docs/architecture.md).
controller_configs:
  lqr: !LqrConfig {}
  mpc: !MpcConfig
    horizon: 200
    terminal_cost: dare
    solver: clarabel
    # 'exact': Riccati recursion over the free inputs, every plan KKT-certified
    # (docs/benchmark.md); 'active_set' the previous default; 'sparse' the
    # (x, u) program; 'naive' rebuilds it every step.
    formulation: exact
  mpc_paper: !PaperMpcConfig
    horizon: 200
    # W = R = 1 (the paper's "same parameters") is unstable on these parameters;
    # see docs/reproduction.md.
    W: 0.01
    newton_tolerance: 1.0e-08
    newton_max_iterations: 10
# Beyond the paper, all off here (see the other shipped scenarios).
seed: 0                    # seeds every random draw (the encoder noise)
computation_delay: false   # true: the torque computed at t_k is applied one period later
sensors:                   # joint-angle encoders; used only when the estimator is enabled
  counts_per_revolution: 0 # counts per turn; 0 = no quantisation
  noise_std: 0.0           # rad
  delay_steps: 0           # 0 or 1 sample
estimator:                 # steady-state Kalman filter; disabled = the true state is fed back
  enabled: false
  process_noise_std: [1.0e-06, 3.0e-04, 1.0e-06, 3.0e-04]  # per step, rad and rad/s
  measurement_noise_std: [1.0e-03, 1.0e-03]                # rad
  initial_estimate: [0.0, 0.0, 0.0, 0.0]
disturbances:
  pulses: []               # e.g. - {link: 1, start: 1.0, duration: 0.1, torque: 3.0}  (s, s, N*m)
  bias_torque: [0.0, 0.0]  # N*m on link 1, link 2
model_error:               # the simulated plant against the URDF, per link; 1 = nominal
  mass_scale: [1.0, 1.0]
  com_scale: [1.0, 1.0]
  inertia_scale: [1.0, 1.0]
