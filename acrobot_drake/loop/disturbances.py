"""External torques on the links: pulses and a constant bias, as a Drake system.

A torque tau on link i is a pure moment about the joint axis (+y) applied to
that link. Its generalized force on (q1, q2), in the plant's velocity order
[shoulder, elbow], is the transpose of the link's angular-velocity Jacobian:
link 1 turns at q1dot, so it gives [tau, 0]; link 2 turns at q1dot + q2dot, so
it gives [tau, tau]. The torques are held over each control period like the
motor torque (pulses start and end on the control grid), so the integrator
never steps over a pulse edge.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import LeafSystem

from acrobot_drake.checks import ScenarioError, check_positive, check_vector, is_multiple
from acrobot_drake.loop.bus import LoopBus, LoopFeature

#: Links a disturbance torque can act on (1: link 1, 2: link 2).
LINKS: tuple[int, ...] = (1, 2)


@dataclasses.dataclass
class TorquePulse:
    """A torque pulse on one link: ``torque`` N*m on [start, start + duration).

    The torque is a pure moment about the joint axis (+y) applied to the link,
    so a pulse on link 2 also acts on the shoulder coordinate (link 2's
    absolute angle is q1 + q2). start and duration are whole numbers of control
    periods (the disturbance is held like the torque); one period is an impulse
    of torque * dt N*m*s.

    Attributes:
        link: 1 or 2.
        start: s, a multiple of dt.
        duration: s, a positive multiple of dt.
        torque: N*m (any sign).
    """

    link: int = 1
    start: float = 0.0
    duration: float = 0.01
    torque: float = 0.0


@dataclasses.dataclass
class DisturbanceConfig:
    """External torques on the links, besides the motor.

    Attributes:
        pulses: torque pulses (see :class:`TorquePulse`).
        bias_torque: (2,) constant torque on link 1 and link 2 for the whole
            run, N*m (same convention as a pulse).
    """

    pulses: list[TorquePulse] = dataclasses.field(default_factory=list)
    bias_torque: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])


#: Generalized force [shoulder, elbow] per unit torque on link 1 and on link 2.
_GENERALIZED_PER_LINK = {1: np.array([1.0, 0.0]), 2: np.array([1.0, 1.0])}


def link_torques_to_generalized(link_torques: np.ndarray) -> np.ndarray:
    """(2,) torques on [link 1, link 2], N*m -> (2,) generalized force [shoulder, elbow], N*m."""
    tau = np.asarray(link_torques, dtype=float)
    return tau[0] * _GENERALIZED_PER_LINK[1] + tau[1] * _GENERALIZED_PER_LINK[2]


def link_torques_at_step(config: DisturbanceConfig, k: int, dt: float) -> np.ndarray:
    """(2,) torques on [link 1, link 2] held on [t_k, t_{k+1}), N*m."""
    tau = np.asarray(config.bias_torque, dtype=float).copy()
    for pulse in config.pulses:
        first = int(round(pulse.start / dt))
        steps = int(round(pulse.duration / dt))
        if first <= k < first + steps:
            tau[pulse.link - 1] += pulse.torque
    return tau


class DisturbanceTorques(LeafSystem):
    """The scenario's disturbances as an applied generalized force.

    Ports:
        output ``generalized_force`` (2): [shoulder, elbow], N*m, for the plant's
            ``applied_generalized_force`` input; held on [t_k, t_{k+1}).
    """

    def __init__(self, *, config: DisturbanceConfig, dt: float):
        """
        Args:
            config: the validated disturbances (pulse times multiples of dt).
            dt: control period, s.
        """
        super().__init__()
        self._config = config
        self._dt = float(dt)
        self._force = self.DeclareDiscreteState(link_torques_to_generalized(link_torques_at_step(config, 0, self._dt)))
        self.DeclareStateOutputPort("generalized_force", self._force)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)

    def _update(self, context, discrete_state) -> None:
        k = int(round(context.get_time() / self._dt))
        tau = link_torques_at_step(self._config, k, self._dt)
        discrete_state.get_mutable_vector(self._force).SetFromVector(link_torques_to_generalized(tau))


class Disturbances(LoopFeature):
    """Scenario field ``disturbances``: pulses and bias as a generalized force on the plant."""

    fields = ("disturbances",)

    def validate(self, scenario) -> None:
        disturbances = scenario.disturbances
        check_vector(disturbances.bias_torque, "disturbances.bias_torque (N*m)", 2)
        for i, pulse in enumerate(disturbances.pulses):
            label = f"disturbances.pulses[{i}]"
            if isinstance(pulse.link, bool) or pulse.link not in LINKS:
                raise ScenarioError(f"{label}.link must be 1 or 2, got {pulse.link!r}")
            check_positive(pulse.start, f"{label}.start (s)", allow_zero=True)
            check_positive(pulse.duration, f"{label}.duration (s)")
            for what, value in (("start", pulse.start), ("duration", pulse.duration)):
                if not is_multiple(value, scenario.dt):
                    raise ScenarioError(
                        f"{label}.{what} must be a whole number of periods dt = {scenario.dt!r} s, got {value!r}"
                    )
            if (
                isinstance(pulse.torque, bool)
                or not isinstance(pulse.torque, (int, float))
                or not math.isfinite(pulse.torque)
            ):
                raise ScenarioError(f"{label}.torque (N*m) must be a finite number, got {pulse.torque!r}")

    def wire(self, bus: LoopBus, scenario) -> None:
        if scenario.disturbances == DisturbanceConfig():
            return
        disturbance = bus.add("disturbances", DisturbanceTorques(config=scenario.disturbances, dt=bus.dt))
        bus.forces.append(disturbance.get_output_port())
