"""The public state vector and the one conversion to and from Drake's order.

Public order (the paper's, used in logs, the CLI, metrics and plots)::

    x = [q1, q1dot, q2, q2dot]    units: [rad, rad/s, rad, rad/s]

Drake's MultibodyPlant order for this model (``plant.GetStateNames()``)::

    [shoulder_q, elbow_q, shoulder_w, elbow_w] = [q1, q2, q1dot, q2dot]

q1 is link 1's angle from the upright vertical, q2 the elbow angle relative to
link 1; q = 0 is upright. Everything else in the package converts through the
functions here, never by indexing Drake's state directly.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

#: Names of the public state, in order.
PUBLIC_STATE_NAMES: tuple[str, ...] = ("q1", "q1dot", "q2", "q2dot")
#: Units of the public state, in order.
PUBLIC_STATE_UNITS: tuple[str, ...] = ("rad", "rad/s", "rad", "rad/s")
#: Indices of the angles in the public state.
ANGLE_INDICES: tuple[int, ...] = (0, 2)

#: The Drake state names, in Drake's order, as each public entry maps to them
#: (suffixes of ``plant.GetStateNames()``; the model instance prefix varies).
DRAKE_STATE_SUFFIXES: tuple[str, ...] = ("shoulder_q", "elbow_q", "shoulder_w", "elbow_w")

# _DRAKE_INDEX_OF_PUBLIC[i] is the Drake index holding public entry i.
_DRAKE_INDEX_OF_PUBLIC = np.array([0, 2, 1, 3])

#: Permutation matrix T (4x4) with ``x_public = T @ x_drake``; T is orthogonal,
#: so ``x_drake = T.T @ x_public``.
PUBLIC_FROM_DRAKE: np.ndarray = np.eye(4)[_DRAKE_INDEX_OF_PUBLIC]


def to_public(x_drake: np.ndarray) -> np.ndarray:
    """Drake-order state(s) -> public order. Accepts shape (4,) or (..., 4)."""
    x_drake = np.asarray(x_drake, dtype=float)
    return x_drake[..., _DRAKE_INDEX_OF_PUBLIC]


def to_drake(x_public: np.ndarray) -> np.ndarray:
    """Public-order state(s) -> Drake order. Accepts shape (4,) or (..., 4)."""
    x_public = np.asarray(x_public, dtype=float)
    out = np.empty_like(x_public)
    out[..., _DRAKE_INDEX_OF_PUBLIC] = x_public
    return out


def linear_model_to_public(A_drake: np.ndarray, B_drake: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Re-express ``xdot = A x + B u`` from Drake's state order in the public one.

    Args:
        A_drake: (4, 4) state matrix in Drake order.
        B_drake: (4, m) input matrix in Drake order.

    Returns:
        (A, B) in public order: ``A = T A_drake T^T``, ``B = T B_drake``.
    """
    T = PUBLIC_FROM_DRAKE
    return T @ A_drake @ T.T, T @ B_drake


def wrap_angle(angle):
    """Angle(s) in rad, e.g. an angle innovation, wrapped into [-pi, pi] by the nearest whole number of turns."""
    return angle - 2.0 * np.pi * np.round(angle / (2.0 * np.pi))


def wrap_angles(x_public: np.ndarray) -> np.ndarray:
    """Wraps q1 and q2 of public state(s) into [-pi, pi] (velocities unchanged).

    Subtracts the nearest whole number of turns, so an angle already in range
    is returned bit for bit.
    """
    x = np.array(x_public, dtype=float, copy=True)
    for i in ANGLE_INDICES:
        x[..., i] -= 2.0 * np.pi * np.round(x[..., i] / (2.0 * np.pi))
    return x


class PublicStateConverter(LeafSystem):
    """Turns the plant's Drake-order state into the public state, angles wrapped.

    Linear feedback designed at the upright must see angles near 0, not 2*pi
    away from it, so q1 and q2 are wrapped into [-pi, pi].

    Ports:
        input ``drake_state`` (4): [q1, q2, q1dot, q2dot] as the plant outputs it.
        output ``x`` (4): [q1, q1dot, q2, q2dot], rad and rad/s, angles wrapped.
    """

    def __init__(self):
        super().__init__()
        self._drake_state = self.DeclareVectorInputPort("drake_state", 4)
        self.DeclareVectorOutputPort("x", 4, self._calc_public)

    def _calc_public(self, context, output: BasicVector) -> None:
        x_drake = self._drake_state.Eval(context)
        output.SetFromVector(wrap_angles(to_public(x_drake)))
