"""The exact MPC's QP built from a design's arrays, and an independent cost, shared by the exact-MPC tests."""

import numpy as np

from acrobot_drake.qp.exact import ExactMpcQp


def make_qp(design, limit, horizon=200, **kwargs):
    """An :class:`ExactMpcQp` on the design's Ad, Bd, Q, R, K, S with |u| <= limit (N*m) over ``horizon`` steps."""
    return ExactMpcQp(
        Ad=design.model.Ad,
        Bd=design.model.Bd,
        Q=design.Q,
        R=design.R,
        K=design.K,
        S=design.S,
        torque_limit=limit,
        horizon=horizon,
        **kwargs,
    )


def sum_v2(design, x0, U):
    """The QP's cost less x0^T S x0, over (R + Bd^T S Bd): sum (u_k + K x_k)^2, by a plain rollout."""
    x, total = np.array(x0, float), 0.0
    for u in U:
        total += (u + design.K[0] @ x) ** 2
        x = design.model.Ad @ x + design.model.Bd[:, 0] * u
    return total
