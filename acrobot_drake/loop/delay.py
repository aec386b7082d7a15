"""Computation delay: the torque computed at t_k is applied on [t_{k+1}, t_{k+2}).

Scenario field ``computation_delay`` (true/false): one control period of
computation between the controller and the motor (0 N*m before the first
computed torque arrives).
"""

from pydrake.systems.primitives import ZeroOrderHold

from acrobot_drake.checks import check_bool
from acrobot_drake.loop.bus import LoopBus, LoopFeature


class ComputationDelay(LoopFeature):
    """A ZeroOrderHold between the controller and the motor."""

    fields = ("computation_delay",)

    def validate(self, scenario) -> None:
        check_bool(scenario.computation_delay, "computation_delay")

    def wire(self, bus: LoopBus, scenario) -> None:
        if not scenario.computation_delay:
            return
        # Samples u at t_k before the controller's update at t_k, i.e. the
        # torque computed at t_{k-1}, and holds it on [t_k, t_{k+1}).
        delay = bus.add("computation_delay", ZeroOrderHold(period_sec=bus.dt, vector_size=1, offset_sec=0.0))
        bus.builder.Connect(bus.command, delay.get_input_port())
        bus.command = delay.get_output_port()
