"""acrobot_drake: discrete LQR and MPC balancing the Spong acrobot, in Drake.

The public state vector everywhere (logs, CLI, metrics, plots) is the paper's
``x = [q1, q1dot, q2, q2dot]`` (rad, rad/s, rad, rad/s): q1 is link 1's angle from
the upright vertical, q2 the elbow angle relative to link 1. ``u`` is the elbow
torque in N*m. :mod:`acrobot_drake.state` is the one place that converts to and
from Drake's internal order ``[q1, q2, v1, v2]``.
"""

__version__ = "0.1.0"
