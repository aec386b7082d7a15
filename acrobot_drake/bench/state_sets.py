"""State sets for benchmarking and testing the MPC beyond its warm closed loop.

Every function returns public states (count, 4) = [q1, q1dot, q2, q2dot] in rad and rad/s (q = 0 upright), drawn
from the numpy Generator it is given, so a seed fixes a set. The sets, from easy to hard for a linear MPC:

- :func:`box_states`: uniform in a box around upright, |q| <= 0.015 f rad, |qdot| <= 0.075 f rad/s, for the
  growing factors f of :data:`BOX_FACTORS`. At 3 N*m, 12 of 60 states of the f = 1 box already cannot be brought
  back within the horizon (measured here), and from f = 20 on none can.
- :func:`fallen_states`: hanging down (q1 near pi), slow.
- :func:`spinning_states`: any angles, joint speeds up to ``max_speed`` (the closed loop's runaway limit,
  100 rad/s).
- :func:`pushed_sequence`: a state sequence (e.g. a closed loop) in which some states jump, as a push of the
  estimate would make them: for warm-started solvers, whose warm start then no longer fits.
- :func:`closed_loop_states`: the states of the closed-loop ``mpc`` run of the default scenario under a torque
  limit (2.5, 3 and 4 N*m in the benchmark).
"""

from __future__ import annotations

import dataclasses

import numpy as np

#: Box half-widths at factor 1: |q| <= 0.015 rad, |qdot| <= 0.075 rad/s (public order).
BOX_HALF_WIDTHS = np.array([0.015, 0.075, 0.015, 0.075])
#: The growing boxes' factors.
BOX_FACTORS = (1, 3, 10, 20)


def box_states(rng: np.random.Generator, count: int, factor: float = 1.0) -> np.ndarray:
    """Uniform states in the box factor * :data:`BOX_HALF_WIDTHS` around upright, (count, 4)."""
    return rng.uniform(-1.0, 1.0, size=(count, 4)) * (factor * BOX_HALF_WIDTHS)


def fallen_states(rng: np.random.Generator, count: int) -> np.ndarray:
    """Hanging down: q1 = pi +- 0.5 rad, q2 within +-0.5 rad, speeds within +-2 rad/s, (count, 4)."""
    x = rng.uniform(-1.0, 1.0, size=(count, 4)) * np.array([0.5, 2.0, 0.5, 2.0])
    x[:, 0] += np.pi
    return x


def spinning_states(rng: np.random.Generator, count: int, max_speed: float = 100.0) -> np.ndarray:
    """Any angles in [-pi, pi], joint speeds uniform up to ``max_speed`` rad/s in magnitude, (count, 4)."""
    x = rng.uniform(-1.0, 1.0, size=(count, 4)) * np.array([np.pi, max_speed, np.pi, max_speed])
    return x


def pushed_sequence(
    states: np.ndarray, rng: np.random.Generator, pushes: int, speed: float = 0.5
) -> tuple[np.ndarray, np.ndarray]:
    """A copy of a state sequence (K, 4) where ``pushes`` states jump by a push of the estimate.

    Each pushed state gets a random joint-speed change of magnitude ``speed`` rad/s per joint (signs at random),
    as an impulsive torque or an estimator reset would; the states after it are unchanged (the sequence is not
    re-simulated: it measures how a warm-started solver copes with a jump, not the closed loop).

    Returns:
        (sequence (K, 4), indices (pushes,) of the pushed states).
    """
    out = np.array(states, dtype=float, copy=True)
    indices = np.sort(rng.choice(np.arange(1, len(out)), size=pushes, replace=False))
    signs = rng.choice([-1.0, 1.0], size=(pushes, 2))
    out[indices, 1] += speed * signs[:, 0]
    out[indices, 3] += speed * signs[:, 1]
    return out, indices


def closed_loop_states(torque_limit: float, duration: float = 5.0, scenario=None) -> np.ndarray:
    """The states (K, 4) of the closed-loop ``mpc`` run of the scenario (the default one if None) under the limit.

    Simulates with the project's current MPC (as ``acrobot_drake.bench.state_sequence`` does).
    """
    from acrobot_drake.controllers import make_controller
    from acrobot_drake.design import design_for
    from acrobot_drake.loop import simulate
    from acrobot_drake.scenario import Scenario

    base = Scenario() if scenario is None else scenario
    sc = dataclasses.replace(base, torque_limit=float(torque_limit), duration=float(duration))
    design = design_for(sc)
    return simulate(scenario=sc, controller=make_controller("mpc", design=design, scenario=sc)).x
