"""``passive``: u = 0, the uncontrolled acrobot (a baseline and an energy check)."""

import dataclasses

from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step


@dataclasses.dataclass
class PassiveConfig:
    """No settings: the torque is always 0."""


class PassiveController(DiscreteController):
    """u = 0: the uncontrolled (passive) acrobot, a baseline and an energy check."""

    def _compute(self, context, x, discrete_state) -> Step:
        return Step(0.0)


KIND = ControllerKind(
    name="passive",
    config=PassiveConfig,
    build=lambda config, *, design, scenario: PassiveController(dt=scenario.dt),
    description="u = 0 (no control): the acrobot falls; energy is conserved",
    validate=lambda config, *, scenario, label: None,
    describe=lambda config, *, design, scenario: "u = 0.",
    color="tab:gray",
    linestyle=":",
)
