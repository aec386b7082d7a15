"""The DLQR: Riccati equation, stability, and realised cost = x0^T S x0."""

import numpy as np
import pytest
import scipy.linalg

from acrobot_drake.design import design_lqr


def test_gain_satisfies_the_discrete_riccati_equation(design):
    Ad, Bd, Q, R, K, S = design.model.Ad, design.model.Bd, design.Q, design.R, design.K, design.S
    gram = R + Bd.T @ S @ Bd
    residual = Ad.T @ S @ Ad - S - Ad.T @ S @ Bd @ np.linalg.solve(gram, Bd.T @ S @ Ad) + Q
    # S has eigenvalues up to ~2e6, so rounding in its terms is ~1e-16 * 2e6 * cond;
    # 1e-8 relative to ||S|| is well above that and far below any real error.
    assert np.abs(residual).max() < 1e-8 * np.abs(S).max(), np.abs(residual).max()
    np.testing.assert_allclose(K, np.linalg.solve(gram, Bd.T @ S @ Ad), rtol=1e-9)
    np.testing.assert_allclose(S, S.T, rtol=0, atol=1e-9 * np.abs(S).max())
    assert np.linalg.eigvalsh(S).min() > 0


def test_riccati_solution_agrees_with_scipy(design):
    # An independent DARE solver (SciPy's Schur method).
    S_ref = scipy.linalg.solve_discrete_are(design.model.Ad, design.model.Bd, design.Q, design.R)
    np.testing.assert_allclose(design.S, S_ref, rtol=1e-7)


def test_closed_loop_eigenvalues_inside_unit_circle(design):
    rho = np.abs(np.linalg.eigvals(design.model.Ad - design.model.Bd @ design.K)).max()
    assert rho < 1.0, rho


def test_realised_cost_on_linear_model_equals_x0_S_x0(design, scenario):
    # sum_k x_k^T Q x_k + u_k^T R u_k under u = -K x on x+ = Ad x + Bd u. The
    # spectral radius is ~0.978, so after 3000 steps the tail is ~1e-29 of the
    # start: the sum is complete to rounding (1e-10 relative).
    Ad, Bd, Q, R, K = design.model.Ad, design.model.Bd, design.Q, design.R, design.K
    x = scenario.x0_array.copy()
    cost = 0.0
    for _ in range(3000):
        u = -K @ x
        cost += x @ Q @ x + u @ R @ u
        x = Ad @ x + Bd @ u
    expected = scenario.x0_array @ design.S @ scenario.x0_array
    assert abs(cost - expected) < 1e-10 * expected, (cost, expected)


def test_lqr_of_a_scalar_system_has_the_closed_form_gain():
    # x+ = a x + b u, Q = q, R = r: S solves S = q + a^2 S r / (r + b^2 S).
    a, b, q, r = 1.2, 0.5, 2.0, 0.7
    K, S = design_lqr(Ad=np.array([[a]]), Bd=np.array([[b]]), Q=np.array([[q]]), R=np.array([[r]]))
    # b^2 S^2 + (r - a^2 r - q b^2) S - q r = 0, positive root.
    c1 = r - a * a * r - q * b * b
    s = (-c1 + np.sqrt(c1 * c1 + 4 * b * b * q * r)) / (2 * b * b)
    assert abs(S[0, 0] - s) < 1e-12 * s
    assert abs(K[0, 0] - a * b * s / (r + b * b * s)) < 1e-12


def test_design_refuses_a_Q_that_cannot_see_the_unstable_modes(design):
    # Q = 0 is positive semi-definite but sees none of the falling modes
    # (eigenvalues e^{6.1 dt}, e^{2.24 dt} > 1): a clear ValueError, not
    # Drake's interpreter exit. A Q weighting only velocities does see them
    # (their eigenvectors move), so it is accepted.
    with pytest.raises(ValueError, match="not detectable"):
        design_lqr(Ad=design.model.Ad, Bd=design.model.Bd, Q=np.zeros((4, 4)), R=design.R)
    K, _ = design_lqr(Ad=design.model.Ad, Bd=design.model.Bd, Q=np.diag([0.0, 1.0, 0.0, 1.0]), R=design.R)
    assert np.abs(np.linalg.eigvals(design.model.Ad - design.model.Bd @ K)).max() < 1.0
