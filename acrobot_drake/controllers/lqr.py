"""``lqr``: the discrete LQR, u_k = clip(-K x_k, +-torque_limit).

K comes from Drake's ``DiscreteTimeLinearQuadraticRegulator`` on the scenario's
zero-order-hold upright model with the scenario's Q and R
(:mod:`acrobot_drake.design`); clipped at the motor's limit (saturated control).
"""

import dataclasses

import numpy as np

from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step
from acrobot_drake.design import Design


@dataclasses.dataclass
class LqrConfig:
    """The clipped DLQR has no settings of its own: Q, R, dt and the torque
    limit are the scenario's, shared by every controller and the cost metric."""


class LqrController(DiscreteController):
    """u_k = clip(-K x_k, +-torque_limit): the DLQR, saturated at the motor limit."""

    def __init__(self, *, design: Design, dt: float):
        super().__init__(dt=dt)
        self._design = design

    def _compute(self, context, x, discrete_state) -> Step:
        return Step(self._design.saturated_lqr(x))


def _build(config: LqrConfig, *, design: Design, scenario) -> LqrController:
    return LqrController(design=design, dt=scenario.dt)


def _validate(config: LqrConfig, *, scenario, label: str) -> None:
    pass


def _describe(config: LqrConfig, *, design: Design, scenario) -> str:
    gain = np.array2string(design.K[0], precision=2, separator=", ")
    return f"u = -K x, K = {gain}, closed-loop spectral radius {design.spectral_radius(design.K):.4f}."


def certified_set(config, *, design: Design, scenario) -> tuple:
    """(P, rho) of the SOS certificate of the clipped LQR at the scenario's limit
    (:func:`acrobot_drake.roa.certify`, V = x^T S x): inside it the clipped LQR
    never saturates and V decreases, so the set is invariant and the run balances."""
    from acrobot_drake.roa import certify

    certificate = certify(scenario, candidate="dare")
    return np.asarray(certificate.P, dtype=float), float(certificate.rho)


KIND = ControllerKind(
    name="lqr",
    config=LqrConfig,
    build=_build,
    description="discrete LQR u = -K x (Drake's DiscreteTimeLinearQuadraticRegulator), clipped to the torque limit",
    validate=_validate,
    describe=_describe,
    color="tab:blue",
    linestyle="-",
    invariant_set=certified_set,
)
