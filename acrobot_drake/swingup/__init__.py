"""Swing-up from hanging: Spong's energy shaping with collocated PFL.

- :mod:`acrobot_drake.swingup.energy`: M, h and the energy of the URDF acrobot in closed form.
- :mod:`acrobot_drake.swingup.law`: the swing-up law ``SpongSwingUp(model, gains).torque(x)``.
- :mod:`acrobot_drake.swingup.search`: a plain RK4 simulation of swing-up + hand-off to
  clipped LQR inside the certified set, and the gain search (``python -m acrobot_drake.swingup.search``).
"""

from acrobot_drake.swingup.energy import AcrobotModel, model_from_urdf
from acrobot_drake.swingup.law import SpongSwingUp, SwingUpGains

__all__ = ["AcrobotModel", "SpongSwingUp", "SwingUpGains", "model_from_urdf"]
