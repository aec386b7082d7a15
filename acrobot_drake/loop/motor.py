"""The motor: every controller's torque passes the same saturation at the scenario's limit.

Whatever the controller itself does about the limit (the LQR clips, the MPC
plans with it), the plant receives ``clip(u, -torque_limit, torque_limit)``;
the torque limit (N*m, ``.inf`` for none) is a scenario-level value because the
controllers and the metrics share it.
"""

import numpy as np
from pydrake.systems.primitives import Saturation

from acrobot_drake.loop.bus import LoopBus, LoopFeature, Signal


class Motor(LoopFeature):
    """Saturation at +-torque_limit, the end of the actuation chain; logs ``u``, the applied torque."""

    fields = ("torque_limit",)

    def wire(self, bus: LoopBus, scenario) -> None:
        limit = float(scenario.torque_limit)
        saturation = bus.add("motor_saturation", Saturation(np.array([-limit]), np.array([limit])))
        bus.builder.Connect(bus.command, saturation.get_input_port())
        bus.command = bus.applied = saturation.get_output_port()
        # The saturation passes through the held (discrete-state) torque.
        bus.signals.append(Signal("u", bus.applied, ("u",), held=True))
