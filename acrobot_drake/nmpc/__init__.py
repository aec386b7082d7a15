"""Nonlinear MPC of the acrobot: the analytic model and the real-time iteration.

- :mod:`acrobot_drake.nmpc.model`: xdot = f(x, u) from the URDF plant's parameters, its
  Jacobians, an RK4 step and its Jacobians, batched over nodes.
- :mod:`acrobot_drake.nmpc.rti`: the real-time-iteration NMPC (one Gauss-Newton SQP step per
  control step, its QP a Drake MathematicalProgram built once), and the converged reference.
"""
