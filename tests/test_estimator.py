"""The steady-state Kalman filter: its Riccati equation, stability, and its error
covariance on the linear model it was designed for."""

import numpy as np
import pytest
import scipy.linalg

from acrobot_drake.loop.estimator import C_ANGLES, design_kalman
from acrobot_drake.scenario import load_scenario

#: The encoders scenario's noise model, and a noisier process for which the
#: error decorrelates fast (spectral radius 0.79 instead of 0.96), so that a
#: short run measures its covariance precisely.
NOISE_MODELS = {
    "encoders": (
        load_scenario("encoders").estimator.process_noise_std,
        load_scenario("encoders").estimator.measurement_noise_std,
    ),
    "fast": ([1e-4, 1e-2, 1e-4, 1e-2], [1e-3, 1e-3]),
}


def _design(design, noise: str, delay_steps: int):
    w, v = NOISE_MODELS[noise]
    return design_kalman(
        model=design.model,
        process_noise_std=np.asarray(w),
        measurement_noise_std=np.asarray(v),
        delay_steps=delay_steps,
    )


@pytest.fixture(
    scope="module",
    params=[("encoders", 0), ("encoders", 1), ("fast", 0), ("fast", 1)],
    ids=["encoders-current", "encoders-predictor", "fast-current", "fast-predictor"],
)
def kalman(request, design):
    return _design(design, *request.param)


@pytest.fixture(scope="module", params=[0, 1], ids=["current-estimate", "predictor"])
def fast_kalman(request, design):
    return _design(design, "fast", request.param)


def test_gain_solves_the_filter_riccati_equation(kalman):
    A, C, W, V, P, L = kalman.Ad, kalman.C, kalman.W, kalman.V, kalman.P, kalman.L
    np.testing.assert_array_equal(C, C_ANGLES)
    S = C @ P @ C.T + V
    residual = A @ P @ A.T - A @ P @ C.T @ np.linalg.solve(S, C @ P @ A.T) + W - P
    # P's entries span ~1e-7 (angles) to ~1e-5 (velocities); a residual of 1e-9
    # relative to the largest is rounding in a 4x4 DARE solve.
    assert np.abs(residual).max() <= 1e-9 * np.abs(P).max(), f"max Riccati residual {np.abs(residual).max():.3g}"
    assert np.all(np.linalg.eigvalsh(P) > 0), "P must be positive definite"
    np.testing.assert_allclose(P, P.T, rtol=0, atol=1e-15 * np.abs(P).max())
    # L is the optimal measurement-update gain for that P ...
    np.testing.assert_allclose(L, P @ C.T @ np.linalg.inv(S), rtol=1e-12)
    # ... and Ad L is Drake's predictor gain, from its own Riccati solver.
    from pydrake.systems.estimators import DiscreteTimeSteadyStateKalmanFilter

    np.testing.assert_allclose(A @ L, DiscreteTimeSteadyStateKalmanFilter(A, C, W, V), rtol=1e-6)
    # And SciPy's DARE, called independently here, gives the same P.
    np.testing.assert_allclose(P, scipy.linalg.solve_discrete_are(A.T, C.T, W, V), rtol=1e-9)


def test_error_dynamics_are_stable(kalman):
    F = kalman.error_dynamics
    radius = np.abs(np.linalg.eigvals(F)).max()
    assert radius < 1.0, f"spectral radius of the error dynamics {radius:.6f}"
    # The plant itself is unstable at the upright, so the filter is doing work.
    assert np.abs(np.linalg.eigvals(kalman.Ad)).max() > 1.0
    # (I - L C) Ad and Ad (I - L C) are similar-spectrum: both forms share eigenvalues.
    other = kalman.Ad @ (np.eye(4) - kalman.L @ kalman.C)
    np.testing.assert_allclose(
        np.sort_complex(np.linalg.eigvals(F)), np.sort_complex(np.linalg.eigvals(other)), atol=1e-9
    )


@pytest.mark.slow
def test_measured_error_covariance_matches_the_predicted_one(fast_kalman, design):
    """On x_{k+1} = Ad x_k + Bd u_k + w_k, y_k = C x_k + v_k with the filter's own
    W and V, LQG feedback u_k = -K x̂_k, the error of the filter's output has the
    predicted steady-state covariance."""
    kalman = fast_kalman
    rng = np.random.default_rng(20261214)
    n_steps, burn_in = 40_000, 500
    W_half, V_half = np.linalg.cholesky(kalman.W), np.linalg.cholesky(kalman.V)
    x = np.zeros(4)
    memory = kalman.initial_memory(np.zeros(4))
    u_previous, y_previous = 0.0, np.zeros(2)
    errors = np.empty((n_steps, 4))
    for k in range(n_steps):
        y = kalman.C @ x + V_half @ rng.standard_normal(2)
        reading = y if kalman.delay_steps == 0 else y_previous
        estimate = kalman.step(memory, reading, u_previous)
        errors[k] = x - estimate
        u = -float(design.K[0] @ estimate)
        x = kalman.Ad @ x + kalman.Bd[:, 0] * u + W_half @ rng.standard_normal(4)
        memory, u_previous, y_previous = estimate, u, y
    e = errors[burn_in:]
    N = e.shape[0]
    measured = e.T @ e / N
    predicted = kalman.error_covariance
    # Tolerance from the run length: e is the AR(1) process e_{k+1} = F e_k +
    # white noise, so its autocovariance is Gamma(h) = F^h Sigma and, for a
    # Gaussian process, the sample variance of entry i has standard deviation
    # sqrt((2/N) sum_{h=-inf}^{inf} Gamma_ii(h)^2) (Bartlett). Allow 5 of those
    # (the seed is fixed, so the test is deterministic; 5 sigma leaves room for
    # the finite burn-in and the asymptotic formula).
    F = kalman.error_dynamics
    gamma, power, total = np.zeros(4), np.eye(4), np.diag(predicted) ** 2
    for _ in range(500):  # rho^500 = 0.79^500 ~ 1e-51: the sum has converged
        power = power @ F
        gamma = np.diag(power @ predicted)
        total = total + 2.0 * gamma**2
    sd = np.sqrt(2.0 * total / N)
    ratio = np.abs(np.diag(measured) - np.diag(predicted)) / sd
    assert np.all(ratio < 5.0), f"measured {np.diag(measured)}, predicted {np.diag(predicted)}, in sd: {ratio}"
    # The test has teeth: the other form's covariance (18-37% apart) is outside the band.
    other = kalman.P if kalman.delay_steps == 0 else (np.eye(4) - kalman.L @ kalman.C) @ kalman.P
    assert np.all(np.abs(np.diag(measured) - np.diag(other)) / sd > 5.0)
    # The error is unbiased: each mean within 5 of its standard errors, whose
    # long-run variance is [(I - F)^-1 Sigma + Sigma (I - F)^-T - Sigma]_ii / N.
    resolvent = np.linalg.solve(np.eye(4) - F, predicted)
    sem = np.sqrt(np.diag(resolvent + resolvent.T - predicted) / N)
    assert np.all(np.abs(e.mean(axis=0)) < 5.0 * sem), f"mean error {e.mean(axis=0)}, standard errors {sem}"
