"""Validation helpers shared by the scenario and every config it holds.

Each check raises :class:`ScenarioError` with a message that names the field
(its path in the scenario, e.g. ``controller_configs.mpc_n50.horizon``) and
quotes the bad value.
"""

from __future__ import annotations

import math

import numpy as np


class ScenarioError(ValueError):
    """A scenario value is malformed or out of range; the message names it."""


def is_number(value) -> bool:
    """True for an int or float that is not a bool."""
    return not isinstance(value, bool) and isinstance(value, (int, float))


def check_positive(value, what: str, *, allow_inf: bool = False, allow_zero: bool = False) -> None:
    """A finite (or, with allow_inf, infinite) number > 0 (>= 0 with allow_zero)."""
    if not is_number(value):
        raise ScenarioError(f"{what} must be a number, got {value!r}")
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ScenarioError(f"{what} must be finite, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ScenarioError(f"{what} must be {bound}, got {value!r}")


def check_int(value, what: str, *, minimum: int, maximum: int | None = None) -> None:
    """An int (not a bool) in [minimum, maximum]."""
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < minimum
        or (maximum is not None and value > maximum)
    ):
        bound = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise ScenarioError(f"{what} must be an integer {bound}, got {value!r}")


def check_bool(value, what: str) -> None:
    if not isinstance(value, bool):
        raise ScenarioError(f"{what} must be true or false, got {value!r}")


def check_choice(value, what: str, choices: tuple[str, ...]) -> None:
    if value not in choices:
        raise ScenarioError(f"{what} must be one of {', '.join(choices)}, got {value!r}")


def check_vector(value, what: str, size: int, *, positive: bool = False, nonnegative: bool = False) -> np.ndarray:
    """``size`` finite numbers (> 0 or >= 0 if asked); returns them as an array."""
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{what} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,):
        raise ScenarioError(f"{what} must have {size} entries, got {value!r}")
    if not np.all(np.isfinite(array)):
        raise ScenarioError(f"{what} must be finite, got {value!r}")
    if positive and not np.all(array > 0):
        raise ScenarioError(f"{what} must be > 0, got {value!r}")
    if nonnegative and not np.all(array >= 0):
        raise ScenarioError(f"{what} must be >= 0, got {value!r}")
    return array


def is_multiple(value: float, dt: float) -> bool:
    """Whether value is a whole number of periods dt (to 1e-9 relative)."""
    return abs(value / dt - round(value / dt)) <= 1e-9 * max(1.0, abs(value / dt))
