"""Swing-up from hanging: Spong's energy shaping with collocated PFL.

- :mod:`acrobot_drake.swingup.energy`: M, h and the energy of the URDF acrobot in closed form.
- :mod:`acrobot_drake.swingup.law`: the swing-up law ``SpongSwingUp(model, gains).torque(x, energy_offset)``,
  its energy adaptation ``TopEnergyAdapter.step(memory, x)`` and the swing-up mode's policy
  ``SwingUpPolicy.step(x, memory) -> (u, memory, captured)`` (law, adaptation, capture).
- :mod:`acrobot_drake.swingup.starts`: the seeded perturbed hanging starts of every report.
- :mod:`acrobot_drake.swingup.montecarlo`: seeded starts through the project's loop.
- :mod:`acrobot_drake.swingup.gainmap`: the gain map's table and figure from a sweep's rows.
"""

from acrobot_drake.swingup.energy import AcrobotModel, model_from_urdf
from acrobot_drake.swingup.law import SpongSwingUp, SwingUpGains

__all__ = ["AcrobotModel", "SpongSwingUp", "SwingUpGains", "model_from_urdf"]
