# The paper's experiment (PAPER.md section 4), on the Spong parameters.
# Units: x0 in [rad, rad/s, rad, rad/s] (public order q1, q1dot, q2, q2dot),
# dt and duration in s, torque_limit in N*m, R and W in 1/(N*m)^2.
name: paper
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
integrator_accuracy: 1.0e-08
mpc:
  horizon: 200
  terminal_cost: dare
  solver: clarabel
  # Exact and fast; 'sparse' is the (x, u) program, 'naive' rebuilds it.
  formulation: active_set
mpc_paper:
  horizon: 200
  # W = R = 1 (the paper's "same parameters") is unstable on these parameters;
  # see README, "Reproducing the paper".
  W: 0.01
  newton_tolerance: 1.0e-08
  newton_max_iterations: 10
