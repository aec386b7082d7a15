"""Discrete-time LQR on the zero-order-hold upright model.

``J = sum_k x_k^T Q x_k + u_k^T R u_k`` minimised by ``u_k = -K x_k``, with
``K = (R + Bd^T S Bd)^-1 Bd^T S Ad`` and S the stabilising solution of the
discrete algebraic Riccati equation (the paper's section 3.3).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from acrobot_drake.linearization import LinearModel, upright_linear_model


def design_lqr(*, Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray, R: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Drake's ``DiscreteTimeLinearQuadraticRegulator`` on (Ad, Bd, Q, R).

    Args:
        Ad: (n, n), Bd: (n, m) discrete model.
        Q: (n, n) symmetric PSD state weight. R: (m, m) symmetric PD input weight.

    Returns:
        (K, S): gain (m, n) with u = -K x, and the Riccati solution S (n, n);
        the optimal cost from x0 is x0^T S x0.

    Raises:
        ValueError: (Ad, Bd) not stabilisable or (Ad, Q) not detectable (PBH
            tests on the modes with |lambda| >= 1), which Drake's solver
            requires. Checked here because Drake's own check ends the
            interpreter (SystemExit) instead of raising an error.
    """
    check_riccati_conditions(Ad=Ad, Bd=Bd, Q=Q)
    K, S = DiscreteTimeLinearQuadraticRegulator(Ad, Bd, Q, R)
    K, S = np.asarray(K), np.asarray(S)
    if not (np.all(np.isfinite(K)) and np.all(np.isfinite(S))):
        raise ValueError("the Riccati solution is not finite (weights too extreme)")
    return K, S


def check_riccati_conditions(*, Ad: np.ndarray, Bd: np.ndarray, Q: np.ndarray) -> None:
    """PBH tests on every mode with |lambda| >= 1: Q must see it (detectability)
    and Bd must reach it (stabilisability)."""
    scale_q = max(float(np.abs(Q).max()), 1e-300)
    scale_b = max(float(np.abs(Bd).max()), 1e-300)
    eigenvalues, right = np.linalg.eig(Ad)
    for lam, v in zip(eigenvalues, right.T, strict=True):
        if abs(lam) >= 1.0 - 1e-12 and np.linalg.norm(Q @ v) <= 1e-9 * scale_q * np.linalg.norm(v):
            raise ValueError(
                f"Q does not weight the mode with eigenvalue {lam:.6g} (|lambda| >= 1) of Ad, so (Ad, Q) is "
                "not detectable, which Drake's DiscreteTimeLinearQuadraticRegulator requires; weight the angles in Q"
            )
    eigenvalues, left = np.linalg.eig(Ad.T)
    for lam, w in zip(eigenvalues, left.T, strict=True):
        if abs(lam) >= 1.0 - 1e-12 and np.linalg.norm(w.conj() @ Bd) <= 1e-9 * scale_b * np.linalg.norm(w):
            raise ValueError(f"the input cannot reach the mode with eigenvalue {lam:.6g} of Ad: not stabilisable")


@dataclasses.dataclass(frozen=True)
class Design:
    """What every controller of one scenario is designed from (public order).

    Attributes:
        model: the upright linear model at the scenario's dt.
        Q: (4, 4) state weight. R: (1, 1) input weight, 1/(N*m)^2.
        K: (1, 4) DLQR gain, N*m per unit state. S: (4, 4) DARE solution.
        torque_limit: |u| bound in N*m (inf for none).
    """

    model: LinearModel
    Q: np.ndarray
    R: np.ndarray
    K: np.ndarray
    S: np.ndarray
    torque_limit: float

    def spectral_radius(self, K: np.ndarray) -> float:
        """max |eig(Ad - Bd K)| of a linear gain K (1, 4) on the discrete model."""
        return float(np.abs(np.linalg.eigvals(self.model.Ad - self.model.Bd @ K)).max())

    def saturated_lqr(self, x: np.ndarray) -> float:
        """u = clip(-K x, -torque_limit, torque_limit), in N*m."""
        u = -float(self.K[0] @ x)
        return float(np.clip(u, -self.torque_limit, self.torque_limit))


def design_for(scenario) -> Design:
    """Linearises, discretises and designs the DLQR for a (validated) scenario."""
    model = upright_linear_model(scenario.dt)
    Q = scenario.Q_array
    R = np.array([[float(scenario.R)]])
    K, S = design_lqr(Ad=model.Ad, Bd=model.Bd, Q=Q, R=R)
    return Design(model=model, Q=Q, R=R, K=K, S=S, torque_limit=float(scenario.torque_limit))
