"""Interchangeable discrete-time controllers with identical ports.

Every controller is a :class:`DiscreteController`, a Drake LeafSystem that
samples the public state every ``dt`` seconds (offset 0, so the first sample is
at t = 0), computes a torque, and holds it as discrete state until the next
sample (zero-order hold). The harness in :mod:`acrobot_drake.simulate` wires
any of them the same way; nothing there asks which controller it is.

Ports (all controllers):
    input ``x`` (4): public state [q1, q1dot, q2, q2dot], rad and rad/s.
    output ``u`` (1): the held elbow torque, N*m.
    output ``solve_time`` (1): wall-clock time of the last update, s.
    output ``fallback`` (1): 1.0 if the last update fell back to saturated LQR.

The outputs are discrete state, so they have no direct feedthrough (no
algebraic loop) and a logger sampling at t_k reads the values computed at
t_{k-1} (Drake publishes before the discrete update at the same instant).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import LeafSystem

from acrobot_drake.lqr import Design
from acrobot_drake.scenario import Scenario


class DiscreteController(LeafSystem):
    """Base class: the sample-and-hold machinery and the saturated-LQR fallback.

    Subclasses implement :meth:`_compute`; it returns the torque in N*m, or None
    when its solve failed or is not to be trusted. Then the controller applies
    the design's saturated LQR for that step and raises its ``fallback`` flag.

    Attributes:
        solves_optimisation: True for controllers whose step is an optimisation
            (their solve times are reported).
    """

    solves_optimisation: bool = False

    def __init__(self, *, design: Design, dt: float):
        """
        Args:
            design: the scenario's linear model, weights, DLQR and torque limit.
            dt: control period, s.
        """
        super().__init__()
        if not (dt > 0 and np.isfinite(dt)):
            raise ValueError(f"dt must be a finite positive period in s, got {dt!r}")
        self._design = design
        self._dt = float(dt)
        self._x_port = self.DeclareVectorInputPort("x", 4)
        self._u_index = self.DeclareDiscreteState(1)
        self._time_index = self.DeclareDiscreteState(1)
        self._fallback_index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("u", self._u_index)
        self.DeclareStateOutputPort("solve_time", self._time_index)
        self.DeclareStateOutputPort("fallback", self._fallback_index)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)

    @property
    def design(self) -> Design:
        return self._design

    @property
    def period(self) -> float:
        """Control period dt, s."""
        return self._dt

    def _compute(self, context, x: np.ndarray, discrete_state) -> float | None:
        raise NotImplementedError

    def _update(self, context, discrete_state) -> None:
        x = np.asarray(self._x_port.Eval(context), dtype=float)
        start = time.perf_counter()
        u = self._compute(context, x, discrete_state)
        elapsed = time.perf_counter() - start
        fallback = u is None or not np.isfinite(u)
        if fallback:
            u = self._design.saturated_lqr(x)
        discrete_state.get_mutable_vector(self._u_index).SetAtIndex(0, float(u))
        discrete_state.get_mutable_vector(self._time_index).SetAtIndex(0, elapsed)
        discrete_state.get_mutable_vector(self._fallback_index).SetAtIndex(0, 1.0 if fallback else 0.0)


class LqrController(DiscreteController):
    """u_k = clip(-K x_k, +-torque_limit): the DLQR, saturated at the motor limit."""

    def _compute(self, context, x, discrete_state) -> float:
        return self._design.saturated_lqr(x)


class PassiveController(DiscreteController):
    """u = 0: the uncontrolled (passive) acrobot, a baseline and an energy check."""

    def _compute(self, context, x, discrete_state) -> float:
        return 0.0


def _make_lqr(*, design: Design, scenario: Scenario) -> DiscreteController:
    return LqrController(design=design, dt=scenario.dt)


def _make_passive(*, design: Design, scenario: Scenario) -> DiscreteController:
    return PassiveController(design=design, dt=scenario.dt)


def _make_mpc(*, design: Design, scenario: Scenario) -> DiscreteController:
    from acrobot_drake.mpc import MpcController

    cfg = scenario.mpc
    return MpcController(
        design=design,
        dt=scenario.dt,
        horizon=cfg.horizon,
        terminal_cost=cfg.terminal_cost,
        solver=cfg.solver,
        formulation=cfg.formulation,
    )


def _make_mpc_paper(*, design: Design, scenario: Scenario) -> DiscreteController:
    from acrobot_drake.paper_mpc import PaperMpcController

    cfg = scenario.mpc_paper
    return PaperMpcController(
        design=design,
        dt=scenario.dt,
        horizon=cfg.horizon,
        W=cfg.W,
        newton_tolerance=cfg.newton_tolerance,
        newton_max_iterations=cfg.newton_max_iterations,
    )


#: Controller name -> factory(*, design, scenario). Names match
#: ``acrobot_drake.scenario.CONTROLLER_NAMES``.
FACTORIES: dict[str, Callable[..., DiscreteController]] = {
    "lqr": _make_lqr,
    "mpc": _make_mpc,
    "mpc_paper": _make_mpc_paper,
    "passive": _make_passive,
}

#: One line per controller, for --help and the README.
DESCRIPTIONS: dict[str, str] = {
    "lqr": "discrete LQR u = -K x (Drake's DiscreteTimeLinearQuadraticRegulator), clipped to the torque limit",
    "mpc": "MathematicalProgram MPC: DARE terminal cost, |u| <= torque limit as a constraint, exact active-set "
    "solve in pre-stabilised variables (or the sparse (x, u) program, mpc.formulation)",
    "mpc_paper": "the paper's MPC: condensed F, G, C = I, no terminal cost, Newton-Raphson, weight W",
    "passive": "u = 0 (no control): the acrobot falls; energy is conserved",
}


def make_controller(name: str, *, design: Design, scenario: Scenario) -> DiscreteController:
    """Builds the named controller for a scenario."""
    try:
        factory = FACTORIES[name]
    except KeyError:
        raise ValueError(f"unknown controller {name!r}; choose from {', '.join(FACTORIES)}") from None
    controller = factory(design=design, scenario=scenario)
    controller.set_name(name)
    return controller
