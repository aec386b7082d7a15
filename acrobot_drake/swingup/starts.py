"""The seeded perturbed hanging starts every swing-up report uses (Monte Carlo, tests).

x0 = [pi, 0, 0, 0] + N(0, std^2) per coordinate (rad, rad/s), from ``numpy.random.default_rng(seed)``.
"""

import math

import numpy as np

#: Standard deviation of each coordinate's perturbation, rad and rad/s.
PERTURBATION_STD = 0.05
#: The seed of the perturbed starts every report uses unless told otherwise.
STARTS_SEED = 2026


def perturbed_starts(count: int, *, seed: int = STARTS_SEED, std: float = PERTURBATION_STD) -> np.ndarray:
    """``count`` seeded starts near hanging, (count, 4): [pi, 0, 0, 0] + N(0, std^2) per coordinate."""
    rng = np.random.default_rng(seed)
    return np.array([math.pi, 0.0, 0.0, 0.0]) + rng.normal(scale=std, size=(count, 4))
