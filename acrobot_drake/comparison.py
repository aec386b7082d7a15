"""The comparison as a library call: validate, design, build every controller, run, measure.

:func:`run_comparison` returns data (:class:`Comparison`); the command-line
tools (:mod:`acrobot_drake.compare`, :mod:`acrobot_drake.scenarios_table`,
:mod:`acrobot_drake.bench`) format and write it.
"""

from __future__ import annotations

import dataclasses
import sys

from acrobot_drake.checks import ScenarioError
from acrobot_drake.controllers import DiscreteController, make_controller, resolve
from acrobot_drake.design import Design, design_for
from acrobot_drake.loop import Trajectory, print_progress, simulate
from acrobot_drake.results.metrics import compute_metrics
from acrobot_drake.scenario import Scenario, validate


@dataclasses.dataclass
class Comparison:
    """The result of :func:`run_comparison`.

    Attributes:
        scenario: the scenario run (validated: every instance's config resolved).
        design: its linear model, weights and DLQR.
        trajectories: controller instance name -> logged run.
        metrics: controller instance name -> metrics (:mod:`acrobot_drake.results.metrics`).
    """

    scenario: Scenario
    design: Design
    trajectories: dict[str, Trajectory]
    metrics: dict[str, dict]


def prepare(scenario: Scenario) -> tuple[Scenario, Design, dict[str, DiscreteController]]:
    """Validates, designs and builds every controller before anything runs.

    Returns:
        (the validated scenario, its design, instance name -> controller).

    Raises:
        ScenarioError: a bad value, or a design that cannot be made from it
            (no stabilising Riccati solution, a singular paper-MPC Hessian).
    """
    scenario = validate(scenario)
    try:
        design = design_for(scenario)
    except ValueError as e:
        raise ScenarioError(f"no LQR for Q = {scenario.Q!r}, R = {scenario.R!r}: {e}") from None
    controllers = {}
    for name in scenario.controllers:
        try:
            controllers[name] = make_controller(name, design=design, scenario=scenario)
        except ValueError as e:
            raise ScenarioError(f"controller {name!r}: {e}") from None
    return scenario, design, controllers


def run_comparison(
    *, scenario: Scenario, progress: bool = False, meldis_lcm=None, realtime_rate: float = 0.0
) -> Comparison:
    """Runs every controller instance of the scenario on the nonlinear plant.

    Args:
        scenario: the scenario (validated here).
        progress: print progress lines to stderr.
        meldis_lcm: a DrakeLcm to publish the scene on for Meldis, or None.
        realtime_rate: target real-time rate for the simulations (0 = fastest).
    """
    scenario, design, controllers = prepare(scenario)
    trajectories, metrics = {}, {}
    for name, controller in controllers.items():
        if progress:
            kind, _ = resolve(name, scenario.controller_configs)
            print(f"running {name}: {kind.description}", file=sys.stderr, flush=True)
        trajectory = simulate(
            scenario=scenario,
            controller=controller,
            meldis_lcm=meldis_lcm,
            realtime_rate=realtime_rate,
            progress=print_progress(name) if progress else None,
        )
        trajectories[name] = trajectory
        metrics[name] = compute_metrics(
            trajectory,
            Q=design.Q,
            R=float(design.R[0, 0]),
            dt=scenario.dt,
            solves=controller.solves_optimisation,
            torque_limit=float(scenario.torque_limit),
        )
    return Comparison(scenario=scenario, design=design, trajectories=trajectories, metrics=metrics)
