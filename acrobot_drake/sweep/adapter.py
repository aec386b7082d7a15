"""The one place the sweep touches the closed loop: :func:`run_one`.

Every run of a sweep goes through :func:`run_one`, which runs the project's own
closed-loop diagram (:mod:`acrobot_drake.loop`, the one ``compare`` runs) and
turns its trajectory into one plain-data row. The sweep has no simulator of its
own.

Per-process cache: the diagram (plant, controller, features, loggers) depends
only on the scenario's structure (:func:`acrobot_drake.loop.closed_loop.structure`:
everything but x0, the seed, the filter's initial estimate and the model
error), so each worker process builds it once per structure and runs it from a
fresh Context per run (every mutable thing, the MPC's working set, the filter's
memory and the encoder noise, lives there: a test shows a reused diagram gives
a new build's logs bit for bit). :data:`_BUILT` holds at most
:data:`_CACHE_SIZE` diagrams.

Runs stop early once their outcome is known (the scenario's ``early_stop``:
lost past an angle, balanced inside a set proven invariant for the
controller); a test shows that this changes no label.
"""

from __future__ import annotations

import math
import time

import numpy as np

from acrobot_drake.controllers import make_controller
from acrobot_drake.design import design_for
from acrobot_drake.loop import RUNAWAY_SPEED, build, run
from acrobot_drake.loop.closed_loop import structure
from acrobot_drake.results.metrics import balanced
from acrobot_drake.scenario import Scenario, ScenarioError, validate
from acrobot_drake.state import PUBLIC_STATE_NAMES

#: Outcome labels of a run.
BALANCED, FELL, RAN_AWAY = "balanced", "fell", "ran away"
OUTCOMES: tuple[str, ...] = (BALANCED, FELL, RAN_AWAY)
#: Stop reasons, by the loop's stop_reason (None: the run went to its end).
STOP_END = "end of run"
STOP_RUNAWAY = f"a joint speed exceeded {RUNAWAY_SPEED:g} rad/s"
STOP_TEXT = {
    None: STOP_END,
    "runaway": STOP_RUNAWAY,
    "lost": "an angle passed the lost bound",
    "balanced": "inside the proven invariant set",
}

#: Columns that are wall-clock measurements, so they differ from run to run;
#: every other column of a row is a deterministic function of its inputs.
TIMING_COLUMNS: tuple[str, ...] = ("solve_time_median_ms", "solve_time_max_ms", "run_wall_s", "run_cpu_s")

_CACHE_SIZE = 32
_BUILT: dict[str, tuple] = {}


def _built(scenario: Scenario):
    """(BuiltLoop, Design) of the scenario's structure, built once per process."""
    scenario = validate(scenario)
    key = repr(structure(scenario))
    entry = _BUILT.get(key)
    if entry is None:
        if len(_BUILT) >= _CACHE_SIZE:
            _BUILT.clear()
        try:
            design = design_for(scenario)
        except ValueError as e:  # as compare's prepare: no stabilising Riccati solution
            raise ScenarioError(f"no LQR for Q = {scenario.Q!r}, R = {scenario.R!r}: {e}") from None
        controller = make_controller(scenario.controllers[0], design=design, scenario=scenario)
        entry = _BUILT[key] = (build(scenario=scenario, controller=controller), design)
    return scenario, entry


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
    scenario, (built, design) = _built(scenario)
    trajectory = run(built, scenario=scenario)
    x, u = trajectory.x, trajectory.u
    R = float(design.R[0, 0])
    ran_away = trajectory.stop_reason == "runaway"
    ok = bool(balanced(trajectory, dt=scenario.dt))
    ms = 1e3 * np.asarray(trajectory.solve_time, dtype=float)
    row = {
        "outcome": BALANCED if ok else (RAN_AWAY if ran_away else FELL),
        "balanced": bool(ok),
        "stop_time_s": float(trajectory.stopped_at)
        if trajectory.stopped_at is not None
        else float(scenario.num_steps * scenario.dt),
        "stop_reason": STOP_TEXT[trajectory.stop_reason],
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
