"""The one place the sweep touches the closed loop: :func:`run_one`.

Every run of a sweep goes through :func:`run_one`, which runs the project's own
simulator (today :func:`acrobot_drake.simulate.simulate`, the function
``compare`` runs) and turns its trajectory into one plain-data row. The sweep
has no simulator of its own; re-wiring it to a new closed loop means changing
this module only.

Per-process cache: designing the controllers (linearisation, DARE) depends only
on the scenario's non-x0 part, so it is done once per worker process and kept
in :data:`_DESIGNS`, keyed by that part's ``repr``. The cache holds pure
functions of its key (it cannot change a result), and stays small (a sweep has
few distinct non-x0 scenarios; it is cleared beyond :data:`_CACHE_SIZE`).

What today's ``simulate`` does not allow, and the new loop should: it builds a
new diagram, Simulator and controller for every run (a Drake system belongs to
one diagram, and the MPC keeps its warm start in the Python instance, so a
controller cannot be reused across runs). The new loop should offer a diagram
built once per non-x0 scenario and re-run from a fresh Context per x0, with all
per-run memory (the MPC's working set, the encoder noise Generator) in that
Context; then this module keeps that diagram in the same cache, and the
early-stopping rules (balanced inside a proven invariant set, lost past a bound)
run inside the loop.
"""

from __future__ import annotations

import dataclasses
import math
import time

import numpy as np

from acrobot_drake.controllers import make_controller
from acrobot_drake.lqr import design_for
from acrobot_drake.metrics import balanced
from acrobot_drake.scenario import Scenario, ScenarioError, validate
from acrobot_drake.simulate import RUNAWAY_SPEED, simulate
from acrobot_drake.state import PUBLIC_STATE_NAMES

#: Outcome labels of a run.
BALANCED, FELL, RAN_AWAY = "balanced", "fell", "ran away"
OUTCOMES: tuple[str, ...] = (BALANCED, FELL, RAN_AWAY)
#: Stop reasons.
STOP_END = "end of run"
STOP_RUNAWAY = f"a joint speed exceeded {RUNAWAY_SPEED:g} rad/s"

#: Columns that are wall-clock measurements, so they differ from run to run;
#: every other column of a row is a deterministic function of its inputs.
TIMING_COLUMNS: tuple[str, ...] = ("solve_time_median_ms", "solve_time_max_ms", "run_wall_s", "run_cpu_s")

_CACHE_SIZE = 64
_DESIGNS: dict[str, object] = {}


def _design(scenario: Scenario):
    """The scenario's Design, built once per process per non-x0 scenario."""
    validate(scenario)
    # The key leaves out what changes per run and not the design (x0, and the
    # filter's initial estimate a sweep sets from x0). repr of a dataclass of
    # plain fields is deterministic, and 100x cheaper than its YAML.
    estimator = dataclasses.replace(scenario.estimator, initial_estimate=[0.0, 0.0, 0.0, 0.0])
    key = repr(dataclasses.replace(scenario, x0=[0.0, 0.0, 0.0, 0.0], estimator=estimator))
    design = _DESIGNS.get(key)
    if design is None:
        if len(_DESIGNS) >= _CACHE_SIZE:
            _DESIGNS.clear()
        try:
            design = design_for(scenario)
        except ValueError as e:  # as compare.prepare: no stabilising Riccati solution
            raise ScenarioError(f"no LQR for Q = {scenario.Q!r}, R = {scenario.R!r}: {e}") from None
        _DESIGNS[key] = design
    return design


def run_one(scenario: Scenario) -> dict:
    """Runs the scenario's single controller from its x0; returns the outcome row.

    Args:
        scenario: a scenario with exactly one controller in ``controllers``
            (validated here, raising ``ScenarioError``).

    Returns:
        A dict of plain Python values:
        ``outcome`` (one of :data:`OUTCOMES`: balanced = the metrics' success
        criterion, |q1|, |q2| <= 0.1 rad over the last 1 s; ran away = stopped
        because a joint speed passed ``RUNAWAY_SPEED``; fell = neither),
        ``balanced`` (bool), ``stop_time_s`` (s), ``stop_reason``, ``cost``
        (sum_k x_k^T Q x_k + R u_k^2, the metrics' cost), ``max_abs_u`` (N*m),
        ``fallbacks`` (steps that fell back to saturated LQR), ``steps`` (control
        steps run), ``xf_q1`` .. ``xf_q2dot`` (final public state, rad, rad/s),
        and the measurements ``solve_time_median_ms``, ``solve_time_max_ms``
        (the controller's per-step wall time), ``run_wall_s``, ``run_cpu_s``.
    """
    if len(scenario.controllers) != 1:
        raise ValueError(f"run_one runs one controller, got {scenario.controllers!r}")
    wall, cpu = time.perf_counter(), time.process_time()
    design = _design(scenario)
    controller = make_controller(scenario.controllers[0], design=design, scenario=scenario)
    trajectory = simulate(scenario=scenario, controller=controller)
    x, u = trajectory.x, trajectory.u
    R = float(design.R[0, 0])
    ran_away = trajectory.stopped_at is not None
    ok = balanced(trajectory, dt=scenario.dt)
    ms = 1e3 * np.asarray(trajectory.solve_time, dtype=float)
    row = {
        "outcome": BALANCED if ok else (RAN_AWAY if ran_away else FELL),
        "balanced": bool(ok),
        "stop_time_s": float(trajectory.stopped_at) if ran_away else float(scenario.num_steps * scenario.dt),
        "stop_reason": STOP_RUNAWAY if ran_away else STOP_END,
        "cost": float(np.einsum("ki,ij,kj->", x, design.Q, x) + R * float(u @ u)),
        "max_abs_u": float(np.abs(u).max()) if u.size else 0.0,
        "fallbacks": int(np.count_nonzero(trajectory.fallback)),
        "steps": int(x.shape[0]),
    }
    for i, name in enumerate(PUBLIC_STATE_NAMES):
        row[f"xf_{name}"] = float(trajectory.x_final[i])
    row["solve_time_median_ms"] = float(np.median(ms)) if ms.size else math.nan
    row["solve_time_max_ms"] = float(ms.max()) if ms.size else math.nan
    row["run_wall_s"] = time.perf_counter() - wall
    row["run_cpu_s"] = time.process_time() - cpu
    return row
