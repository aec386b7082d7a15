"""Metrics of a logged trajectory, all computed from the logs alone.

Definitions (public state, SI units):

- ``peak_abs[s]``: max_k |s_k| over the run, per state s.
- ``settling_time_s[s]``: the time after which |s| stays within 2% of its
  ``peak_abs``: t_{j+1} for the last sample j with |s_j| > 0.02 * peak_abs, 0 if
  no sample exceeds it, and None (JSON null) if the final sample still does
  (the signal had not settled when the run ended).
- ``max_abs_u``: max_k |u_k|, N*m.
- ``cost``: sum_k x_k^T Q x_k + R u_k^2 over the logged steps, with one Q, R
  (the scenario's) for every controller, so the numbers are comparable.
- ``final_state_norm``: ||x(T)||_2 at the end time T (mixed rad and rad/s, as in
  the paper's state).
- ``fallbacks``: steps where the controller used its fallback policy.
- ``solve_time_ms``: median, p99 and max of the controller's per-step wall
  time, ms (for controllers that solve an optimisation problem).
- ``success``: the acrobot stays balanced: over the last ``SUCCESS_WINDOW_S``
  seconds of the run and at its end, |q1| and |q2| (wrapped to [-pi, pi]) stay
  within ``SUCCESS_BAND_RAD`` of upright. None (JSON null: undefined) for a run
  shorter than that window, which could be falling while it is in the band;
  False for a run stopped as a runaway.
- ``stopped_at_s``, ``stop_reason``: None, or the time the run was stopped
  early and why (``runaway``: a joint speed exceeded
  ``acrobot_drake.loop.RUNAWAY_SPEED``; ``lost`` or ``balanced``: the
  scenario's early-stop rules); the other metrics then cover only the steps
  completed, and ``success`` is true only for ``balanced``.
- ``torque_limit_fraction``: the fraction of steps whose applied |u| is at the
  torque limit (within 1e-6 relative); 0 without a limit.
- ``first_mode_change_s``, ``mode_changes`` (only for a controller that logs a
  ``mode`` signal, e.g. ``swingup``): the first logged t_k whose mode differs
  from 0, the mode every controller's discrete state starts in (None if it never
  does), and the number of steps at which the mode changed (a change at step 0
  counts). For ``swingup`` that is the swing-up time, the first entry into the
  hand-off set.
- ``estimation_rms[s]`` (only when a Kalman filter ran): sqrt(mean_k (x_k -
  x̂_k)^2) per state, angle differences wrapped, rad and rad/s.
"""

from __future__ import annotations

import numpy as np

from acrobot_drake.loop import Trajectory
from acrobot_drake.state import ANGLE_INDICES, PUBLIC_STATE_NAMES, wrap_angles

#: Fraction of the peak that bounds the settling band.
SETTLING_BAND = 0.02
#: Success band: |q1|, |q2| <= this, rad, over the final window.
SUCCESS_BAND_RAD = 0.1
#: Success window: the last this many seconds of the run, s.
SUCCESS_WINDOW_S = 1.0


def settling_time(t: np.ndarray, signal: np.ndarray, *, dt: float, band: float = SETTLING_BAND) -> float | None:
    """Time after which |signal| stays within ``band`` * its peak absolute value.

    Args:
        t: (K,) sample times, s. signal: (K,) samples. dt: sample period, s.

    Returns:
        Seconds, or None if the last sample is still outside the band.
    """
    magnitude = np.abs(np.asarray(signal, dtype=float))
    peak = float(magnitude.max()) if magnitude.size else 0.0
    outside = np.nonzero(magnitude > band * peak)[0]
    if peak == 0.0 or outside.size == 0:
        return 0.0
    last = int(outside[-1])
    if last == magnitude.size - 1:
        return None
    return float(t[last] + dt)


def balanced(trajectory: Trajectory, *, dt: float) -> bool | None:
    """Whether |q1| and |q2| stay within SUCCESS_BAND_RAD over the last
    SUCCESS_WINDOW_S seconds and at the end; None if the run is shorter than
    that window (see the module docstring)."""
    if trajectory.stopped_at is not None:
        # Stopped early: balanced only inside a proven invariant set.
        return trajectory.stop_reason == "balanced"
    window = max(1, int(round(SUCCESS_WINDOW_S / dt)))
    if trajectory.t.size < window:
        return None
    states = np.vstack([trajectory.x[-window:], trajectory.x_final[None, :]])
    angles = wrap_angles(states)[:, list(ANGLE_INDICES)]
    return bool(np.all(np.isfinite(angles)) and np.abs(angles).max() <= SUCCESS_BAND_RAD)


def torque_limit_fraction(u: np.ndarray, torque_limit: float) -> float:
    """Fraction of the steps with |u| at the limit (relative 1e-6); 0 for no limit."""
    if not np.isfinite(torque_limit):
        return 0.0
    return float(np.mean(np.abs(u) >= torque_limit * (1.0 - 1e-6)))


def mode_metrics(trajectory: Trajectory) -> dict:
    """``first_mode_change_s`` and ``mode_changes`` of a trajectory with a ``mode`` signal (module docstring)."""
    mode = np.asarray(trajectory.signals["mode"], dtype=float).reshape(-1)
    changed = np.flatnonzero(mode != 0.0)
    steps = np.concatenate([[0.0], mode])
    return {
        "first_mode_change_s": float(trajectory.t[changed[0]]) if changed.size else None,
        "mode_changes": int(np.count_nonzero(np.diff(steps))),
    }


def compute_metrics(
    trajectory: Trajectory,
    *,
    Q: np.ndarray,
    R: float,
    dt: float,
    solves: bool,
    torque_limit: float = float("inf"),
) -> dict:
    """The metrics of one trajectory (see the module docstring).

    Args:
        trajectory: the logged run.
        Q: (4, 4) common state weight. R: common input weight, 1/(N*m)^2.
        dt: control period, s.
        solves: whether the controller solves an optimisation problem (then
            ``solve_time_ms`` is reported).
        torque_limit: the motor's |u| limit, N*m.
    """
    x, u = trajectory.x, trajectory.u
    metrics = {
        "settling_time_s": {
            name: settling_time(trajectory.t, x[:, i], dt=dt) for i, name in enumerate(PUBLIC_STATE_NAMES)
        },
        "peak_abs": {name: float(np.abs(x[:, i]).max()) for i, name in enumerate(PUBLIC_STATE_NAMES)},
        "max_abs_u": float(np.abs(u).max()),
        "cost": float(np.einsum("ki,ij,kj->", x, Q, x) + R * float(u @ u)),
        "final_state_norm": float(np.linalg.norm(trajectory.x_final)),
        "fallbacks": int(np.count_nonzero(trajectory.fallback)),
        "success": balanced(trajectory, dt=dt),
        "stopped_at_s": trajectory.stopped_at,
        "stop_reason": trajectory.stop_reason,
        "torque_limit_fraction": torque_limit_fraction(u, torque_limit),
    }
    if "mode" in trajectory.signals:
        metrics.update(mode_metrics(trajectory))
    if trajectory.x_hat is not None:
        error = wrap_angles(x - trajectory.x_hat)
        metrics["estimation_rms"] = {
            name: float(np.sqrt(np.mean(error[:, i] ** 2))) for i, name in enumerate(PUBLIC_STATE_NAMES)
        }
    if solves:
        ms = 1e3 * trajectory.solve_time
        metrics["solve_time_ms"] = {
            "median": float(np.median(ms)),
            "p99": float(np.percentile(ms, 99)),
            "max": float(ms.max()),
        }
    return metrics
