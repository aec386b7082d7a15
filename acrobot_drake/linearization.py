"""Linearisation at the upright and zero-order-hold discretisation, with Drake.

Both results are in the public state order [q1, q1dot, q2, q2dot].
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import DiscreteTimeApproximation
from pydrake.systems.primitives import Linearize, LinearSystem

from acrobot_drake.plant import make_plant, set_public_state
from acrobot_drake.state import linear_model_to_public


def linearize_upright(plant: MultibodyPlant | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Linearises the plant at x = 0 (upright), u = 0 with Drake's ``Linearize``.

    Args:
        plant: a finalised continuous plant not registered with a SceneGraph;
            defaults to :func:`acrobot_drake.plant.make_plant`.

    Returns:
        (A, B): (4, 4) and (4, 1), public order, for xdot = A x + B u
        (x in rad and rad/s, u in N*m).
    """
    plant = plant or make_plant()
    context = plant.CreateDefaultContext()
    set_public_state(plant, context, np.zeros(4))
    plant.get_actuation_input_port().FixValue(context, np.zeros(1))
    linear = Linearize(
        plant,
        context,
        input_port_index=plant.get_actuation_input_port().get_index(),
        output_port_index=plant.get_state_output_port().get_index(),
    )
    return linear_model_to_public(linear.A(), linear.B())


def discretize(A: np.ndarray, B: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Zero-order-hold discretisation with Drake's ``DiscreteTimeApproximation``.

    Args:
        A: (n, n) continuous state matrix.
        B: (n, m) continuous input matrix.
        dt: sample period, s (> 0).

    Returns:
        (Ad, Bd) with x[k+1] = Ad x[k] + Bd u[k], Ad = e^{A dt},
        Bd = int_0^dt e^{A tau} dtau B.
    """
    if not (isinstance(dt, (int, float)) and np.isfinite(dt) and dt > 0):
        # Drake's DiscreteTimeApproximation accepts dt <= 0 without complaint.
        raise ValueError(f"dt must be a finite period > 0 in s, got {dt!r}")
    n, m = B.shape
    continuous = LinearSystem(A=A, B=B, C=np.zeros((0, n)), D=np.zeros((0, m)))
    discrete = DiscreteTimeApproximation(continuous, dt)
    return np.array(discrete.A()), np.array(discrete.B())


@dataclasses.dataclass(frozen=True)
class LinearModel:
    """The upright linear model in both forms (public order).

    Attributes:
        A, B: continuous model, (4, 4) and (4, 1).
        Ad, Bd: zero-order-hold discrete model at period ``dt``.
        dt: sample period, s.
    """

    A: np.ndarray
    B: np.ndarray
    Ad: np.ndarray
    Bd: np.ndarray
    dt: float


def upright_linear_model(dt: float, plant: MultibodyPlant | None = None) -> LinearModel:
    """Linearises at the upright and discretises at period ``dt`` (s)."""
    A, B = linearize_upright(plant)
    Ad, Bd = discretize(A, B, dt)
    return LinearModel(A=A, B=B, Ad=Ad, Bd=Bd, dt=dt)
