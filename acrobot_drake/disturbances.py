"""External torques on the links: pulses and a constant bias, as a Drake system.

A torque tau on link i is a pure moment about the joint axis (+y) applied to
that link. Its generalized force on (q1, q2), in the plant's velocity order
[shoulder, elbow], is the transpose of the link's angular-velocity Jacobian:
link 1 turns at q1dot, so it gives [tau, 0]; link 2 turns at q1dot + q2dot, so
it gives [tau, tau]. The torques are held over each control period like the
motor torque (pulses start and end on the control grid), so the integrator
never steps over a pulse edge.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import LeafSystem

from acrobot_drake.scenario import DisturbanceConfig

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
