"""The extended Kalman filter (estimator.kind: ekf): its limit at the upright, its consistency
along a seeded swing-up, determinism from a fresh Context, and its config's validation."""

import dataclasses

import numpy as np
import pytest

from acrobot_drake.checks import ScenarioError
from acrobot_drake.comparison import prepare
from acrobot_drake.linearization import upright_linear_model
from acrobot_drake.loop import build, run
from acrobot_drake.loop.ekf import ExtendedKalmanFilter, initial_covariance
from acrobot_drake.loop.estimator import design_kalman
from acrobot_drake.scenario import load_scenario, merge_yaml, validate
from acrobot_drake.state import wrap_angles
from tests.logs_equal import assert_same_logs

SCENARIO = "swing-up-encoders"


def _noise(scenario):
    cfg = scenario.estimator
    return np.asarray(cfg.process_noise_std, dtype=float), np.asarray(cfg.measurement_noise_std, dtype=float)


def _ekf(scenario, delay_steps=None, substeps=None, plain=False) -> ExtendedKalmanFilter:
    """The scenario's filter built from its fields (``plain``: without the mass estimate, 4 states)."""
    w, v = _noise(scenario)
    return ExtendedKalmanFilter.make(
        dt=scenario.dt,
        process_noise_std=w,
        measurement_noise_std=v,
        delay_steps=scenario.sensors.delay_steps if delay_steps is None else delay_steps,
        substeps=scenario.estimator.substeps if substeps is None else substeps,
        mass_scale_std=scenario.estimator.mass_scale_std,
        estimate_masses=scenario.estimator.estimate_masses and not plain,
        mass_walk_std=0.0 if plain else scenario.estimator.mass_walk_std,
    )


def _run(scenario, controller="swingup_lqr"):
    scenario = dataclasses.replace(scenario, controllers=[controller])
    scenario, _, controllers = prepare(scenario)
    built = build(scenario=scenario, controller=controllers[controller])
    return scenario, built, run(built, scenario=scenario)


def _replay(ekf: ExtendedKalmanFilter, scenario, trajectory):
    """The filter run offline on a trajectory's logged readings and applied torques: (K, 4), (K, 4, 4)."""
    cfg = scenario.estimator
    return ekf.replay(cfg.initial_estimate, initial_covariance(cfg.initial_std), trajectory.signals["y"], trajectory.u)


@pytest.mark.parametrize("delay_steps", [0, 1], ids=["current-estimate", "predictor"])
def test_gain_at_the_upright_converges_to_the_steady_state_kalman_gain(delay_steps):
    scenario = load_scenario("encoders")
    w, v = _noise(scenario)
    steady = design_kalman(
        model=upright_linear_model(scenario.dt), process_noise_std=w, measurement_noise_std=v, delay_steps=delay_steps
    )
    ekf = _ekf(scenario, delay_steps=delay_steps, substeps=1)
    # At the upright fixed point (x̂ = 0, u = 0, readings 0) the EKF's covariance recursion is the
    # Riccati recursion of its Jacobian G; from a wide P_0 it converges in well under 3000 steps
    # (the error dynamics' spectral radius is 0.96 per step).
    x, P = np.zeros(4), initial_covariance([0.05] * 4)
    for k in range(3000):
        x, P = ekf.step(x, P, np.zeros(2), 0.0, first=k == 0)
    np.testing.assert_array_equal(x, np.zeros(4))  # the upright at rest is a fixed point of the filter
    P_prior = ekf.predict(x, P, 0.0)[1] if delay_steps == 0 else P
    # G is RK4's Jacobian over one period, Ad the exact zero-order hold e^{A dt}: they differ by
    # RK4's truncation, 3.3e-8 relative here, and the gains by 7.4e-8 (measured). 1e-6 leaves
    # room for rounding; a wrong model (the hanging linearisation, a sign) is off by O(1).
    _, G = ekf.propagate(np.zeros(4), 0.0)
    np.testing.assert_allclose(G, steady.Ad, rtol=0, atol=1e-6 * np.abs(steady.Ad).max())
    np.testing.assert_allclose(ekf.gain(P_prior), steady.L, rtol=0, atol=1e-6 * np.abs(steady.L).max())
    # The output's covariance is the steady-state filter's error covariance, to the same tolerance.
    np.testing.assert_allclose(P, steady.error_covariance, rtol=0, atol=1e-6 * np.abs(steady.error_covariance).max())


def test_prediction_jacobian_with_substeps_equals_finite_differences():
    ekf = _ekf(load_scenario(SCENARIO), substeps=3, plain=True)
    x, u = np.array([2.5, -3.0, 0.7, 6.0]), 2.0  # a swinging state, far from upright
    _, G = ekf.propagate(x, u)
    h = 1e-6
    G_fd = np.column_stack(
        [(ekf.propagate(x + h * e, u)[0] - ekf.propagate(x - h * e, u)[0]) / (2 * h) for e in np.eye(4)]
    )
    # Central differences of step 1e-6 on an O(1) map: truncation ~1e-12 times the third
    # derivative, rounding ~1e-16 / 1e-6 = 1e-10; 1e-7 bounds both with margin.
    np.testing.assert_allclose(G, G_fd, rtol=0, atol=1e-7)
    # Three substeps of dt/3 match the finer model better than one step, not identically.
    one = _ekf(load_scenario(SCENARIO), substeps=1, plain=True).propagate(x, u)[0]
    fine = _ekf(load_scenario(SCENARIO), substeps=30, plain=True).propagate(x, u)[0]
    assert np.abs(ekf.propagate(x, u)[0] - fine).max() < np.abs(one - fine).max()


def _plant_rk4(plant, context, x, u, dt):
    """One RK4 step of dt (s) on the MultibodyPlant's own time derivatives (its context's parameters)."""
    from acrobot_drake.plant import set_public_state
    from acrobot_drake.state import to_public

    def f(z):
        set_public_state(plant, context, z)
        plant.get_actuation_input_port().FixValue(context, [u])
        return to_public(plant.EvalTimeDerivatives(context).CopyToVector())

    k1 = f(x)
    k2 = f(x + 0.5 * dt * k1)
    k3 = f(x + 0.5 * dt * k2)
    k4 = f(x + dt * k3)
    return x + dt / 6.0 * (k1 + 2 * k2 + 2 * k3 + k4)


def test_mass_sensitivity_is_the_plants_under_the_scenarios_model_error():
    # G_theta's column i is dF/dtheta_i, theta_i the relative error of link i's mass and central inertia. Checked
    # against the MultibodyPlant itself with model_error's own scaling (apply_model_error on its context) and
    # RK4 on its time derivatives: central secant of step 1e-3, truncation ~1e-6 relative, tolerance 1e-5
    # relative to the column. At the upright at rest nothing moves, whatever the masses: G_theta = 0.
    from acrobot_drake.loop.model_error import ModelErrorConfig, apply_model_error
    from acrobot_drake.plant import make_plant

    ekf = _ekf(load_scenario(SCENARIO), plain=True)
    x, u = np.array([2.5, -3.0, 0.7, 6.0]), 2.0  # a swinging state
    G_theta = ekf.mass_sensitivity(x, u)
    plant = make_plant()
    step = 1e-3
    for i in range(2):
        ends = []
        for sign in (1.0, -1.0):
            context = plant.CreateDefaultContext()
            scale = [1.0, 1.0]
            scale[i] += sign * step
            apply_model_error(plant, context, ModelErrorConfig(mass_scale=scale))
            ends.append(_plant_rk4(plant, context, x, u, ekf.dt))
        secant = (ends[0] - ends[1]) / (2 * step)
        assert np.abs(secant).max() > 1e-3  # the masses matter here (the test is not vacuous)
        np.testing.assert_allclose(G_theta[:, i], secant, rtol=0, atol=1e-5 * np.abs(secant).max())
    assert np.abs(ekf.mass_sensitivity(np.zeros(4), 0.0)).max() < 1e-12
    certain = dataclasses.replace(ekf, mass_scale_std=(0.0, 0.0))
    assert np.array_equal(certain.process_noise(x, u), ekf.W)  # mass_scale_std 0: W alone
    uncertain = dataclasses.replace(ekf, mass_scale_std=(0.1, 0.2))
    expected = ekf.W + 0.01 * np.outer(G_theta[:, 0], G_theta[:, 0]) + 0.04 * np.outer(G_theta[:, 1], G_theta[:, 1])
    np.testing.assert_allclose(uncertain.process_noise(x, u), expected, rtol=1e-12, atol=0)


def test_angles_wrap_across_pi():
    # Hanging near q1 = pi: a reading just past -pi and a prior just below pi are 2 mrad
    # apart, and the correction moves the estimate by a fraction of 2 mrad, not of 2 pi.
    ekf = _ekf(load_scenario(SCENARIO), plain=True)
    P = initial_covariance([0.05] * 4)
    x = np.array([np.pi - 1e-3, 0.0, 0.0, 0.0])
    x_post, _ = ekf.step(x, P, np.array([-np.pi + 1e-3, 0.0]), 0.0, first=True)
    assert abs(wrap_angles(x_post - np.array([np.pi + 1e-3, 0, 0, 0]))[0]) < 1e-4
    assert -np.pi <= x_post[0] <= np.pi


@pytest.fixture(scope="module")
def swing():
    """One seeded 30 s swing-up with encoders and the EKF (the shipped scenario)."""
    scenario, _, trajectory = _run(load_scenario(SCENARIO))
    return scenario, trajectory


@pytest.mark.slow
def test_swing_up_with_the_ekf_hands_off_and_balances(swing):
    from acrobot_drake.results.metrics import balanced

    scenario, trajectory = swing
    mode = trajectory.signals["mode"].ravel()
    assert mode[0] == 0 and mode[-1] == 1, "the swing-up hands off to the balancing controller"
    assert balanced(trajectory, dt=scenario.dt), "the true state ends balanced"
    # The logged estimate is the filter run on the logged readings and applied torques.
    x_hat, _ = _replay(_ekf(scenario), scenario, trajectory)
    np.testing.assert_array_equal(x_hat, trajectory.signals["x_hat"])


@pytest.mark.slow
def test_ekf_error_is_consistent_with_its_covariance_along_the_swing(swing):
    scenario, trajectory = swing
    _, P = _replay(_ekf(scenario), scenario, trajectory)
    e = wrap_angles(trajectory.x - trajectory.signals["x_hat"])
    mode = trajectory.signals["mode"].ravel()
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(P), e)
    for phase, rows in (("swing-up", mode == 0), ("balance", mode == 1)):
        rows = rows & (np.arange(len(mode)) >= 50)  # past the first 0.5 s of P_0's transient
        # For a consistent filter e^T P^-1 e is chi-square with 4 degrees of freedom: mean 4.
        # The errors are autocorrelated and the filter is conservative by design (W is a margin:
        # the simulated plant has no process noise), measured 1.9 (swing-up) and 1.9 (balance) with the
        # masses estimated; an overconfident filter (here, the upright one swinging) is off by orders of magnitude.
        assert 1.0 <= nees[rows].mean() <= 6.0, f"{phase}: mean NEES {nees[rows].mean():.3f}"
        # The chi-square(4) 99.9% quantile is 18.47: beyond it in at most 1% of the steps.
        assert (nees[rows] > 18.47).mean() <= 0.01, phase
        # Per coordinate, the RMS error against the filter's own predicted std: measured
        # 0.57-0.92; within [0.3, 1.5] allows the design margin and no overconfidence.
        ratio = np.sqrt((e[rows] ** 2).mean(0)) / np.sqrt(np.einsum("kii->ki", P[rows]).mean(0))
        assert np.all((ratio >= 0.3) & (ratio <= 1.5)), f"{phase}: RMS / predicted std {ratio}"
    # The steady-state filter on the same readings: off by orders of magnitude while swinging.
    cfg = scenario.estimator
    steady = design_kalman(
        model=upright_linear_model(scenario.dt),
        process_noise_std=np.asarray(cfg.process_noise_std),
        measurement_noise_std=np.asarray(cfg.measurement_noise_std),
        delay_steps=0,
    )
    memory, e_steady = steady.initial_memory(np.asarray(cfg.initial_estimate)), []
    for k, y in enumerate(trajectory.signals["y"]):
        memory = steady.step(memory, y, trajectory.u[k - 1] if k else 0.0, first=k == 0)
        e_steady.append(wrap_angles(trajectory.x[k] - memory))
    swinging = mode == 0
    rms_steady = np.sqrt((np.array(e_steady)[swinging] ** 2).mean(0))
    rms_ekf = np.sqrt((e[swinging] ** 2).mean(0))
    assert np.all(rms_steady > 100 * rms_ekf), (rms_steady, rms_ekf)


@pytest.mark.parametrize("delay_steps", [0, 1], ids=["current-estimate", "predictor"])
def test_logged_estimate_is_the_filter_on_the_logged_readings_and_applied_torques(delay_steps):
    # 1 s of swing-up from hanging: far from upright, the motor at its limit part of the time.
    scenario = merge_yaml(load_scenario(SCENARIO), f"{{duration: 1.0, sensors: {{delay_steps: {delay_steps}}}}}")
    scenario, _, trajectory = _run(scenario)
    x_hat, _ = _replay(_ekf(scenario), scenario, trajectory)
    # The same operations on the same data: equal bit for bit.
    np.testing.assert_array_equal(x_hat, trajectory.signals["x_hat"])
    if delay_steps == 1:
        # No reading exists at t_0: the estimate there is the initial estimate itself.
        np.testing.assert_array_equal(trajectory.signals["x_hat"][0], scenario.estimator.initial_estimate)
    # Hanging and swinging, the estimate tracks the angles to about one encoder count (1.5 mrad;
    # measured max 0.95 mrad here with fresh readings, 1.2 mrad with late ones, 2.0 mrad over a
    # whole 30 s swing of another seed). 1e-2 rad is a wide margin; the upright filter is off by
    # ~1 rad. With
    # late readings row 0 is the initial estimate, 0.03 rad from x0 by construction: skipped.
    e = wrap_angles(trajectory.x - trajectory.signals["x_hat"])[delay_steps:, [0, 2]]
    assert np.abs(e).max() < 1e-2


def test_same_seed_same_bits_from_a_fresh_context():
    short = dataclasses.replace(load_scenario(SCENARIO), duration=2.0)
    scenario, built, first = _run(short)
    # The covariance is discrete state in the Context: a second run of the same diagram starts
    # from the initial covariance again, not from where the first run left it.
    assert_same_logs(first, run(built, scenario=scenario))
    # A diagram built anew gives the same bits.
    assert_same_logs(first, _run(short)[2])
    # Another noise seed: other readings, so another estimate.
    other = run(built, scenario=dataclasses.replace(scenario, seed=scenario.seed + 1))
    assert not np.array_equal(other.signals["y"], first.signals["y"])
    assert not np.array_equal(other.signals["x_hat"], first.signals["x_hat"])
    # And back: the first seed's run again, bit for bit.
    assert_same_logs(first, run(built, scenario=scenario))
    # The filter's memory is its state (4, and the 2 mass scales) and covariance, declared in the Context.
    context = built.diagram.CreateDefaultContext()
    kalman = built.loop.systems["kalman_filter"]
    sub = kalman.GetMyContextFromRoot(context)
    assert sub.num_discrete_state_groups() == 2
    ekf = ExtendedKalmanFilter.for_scenario(scenario)
    assert ekf.size == 6
    np.testing.assert_array_equal(
        sub.get_discrete_state(0).get_value(), np.concatenate([scenario.estimator.initial_estimate, [0.0, 0.0]])
    )
    P0 = np.zeros((6, 6))
    P0[:4, :4] = initial_covariance(scenario.estimator.initial_std)
    P0[4:, 4:] = np.diag(np.square(scenario.estimator.mass_scale_std))
    np.testing.assert_array_equal(sub.get_discrete_state(1).get_value(), P0.ravel())


@pytest.mark.parametrize(
    "text, field",
    [
        ("{estimator: {kind: ukf}}", "estimator.kind"),
        ("{estimator: {kind: ekf, initial_std: [0.1, 0.1, 0.1]}}", "estimator.initial_std"),
        ("{estimator: {kind: ekf, initial_std: [0.1, -0.1, 0.1, 0.1]}}", "estimator.initial_std"),
        ("{estimator: {kind: ekf, substeps: 0}}", "estimator.substeps"),
        # The YAML loader rejects a float for an int field itself, naming the key.
        ("{estimator: {kind: ekf, substeps: 1.5}}", "substeps"),
        ("{estimator: {kind: ekf, measurement_noise_std: [0.0, 1.0e-3]}}", "estimator.measurement_noise_std"),
        (
            "{estimator: {kind: ekf, process_noise_std: [1.0e-6, -3.0e-4, 1.0e-6, 3.0e-4]}}",
            "estimator.process_noise_std",
        ),
        # Settings of the EKF with the steady-state filter would silently do nothing.
        ("{estimator: {kind: steady_state, substeps: 4}}", "estimator.substeps"),
        ("{estimator: {kind: steady_state, initial_std: [0.1, 0.1, 0.1, 0.1]}}", "estimator.initial_std"),
        ("{estimator: {kind: steady_state, mass_scale_std: [0.1, 0.1]}}", "estimator.mass_scale_std"),
        ("{estimator: {kind: ekf, mass_scale_std: [0.1, -0.1]}}", "estimator.mass_scale_std"),
        ("{estimator: {kind: ekf, mass_scale_std: [0.1]}}", "estimator.mass_scale_std"),
        (
            "{estimator: {kind: steady_state, mass_scale_std: [0.0, 0.0], estimate_masses: true}}",
            "estimator.estimate_masses",
        ),
        ("{estimator: {kind: ekf, estimate_masses: true, mass_scale_std: [0.0, 0.1]}}", "estimator.estimate_masses"),
        ("{estimator: {kind: ekf, mass_walk_std: 1.0e-4, estimate_masses: false}}", "estimator.mass_walk_std"),
        ("{estimator: {kind: ekf, estimate_masses: true, mass_walk_std: -1.0}}", "estimator.mass_walk_std"),
    ],
)
def test_bad_ekf_config_is_rejected_naming_the_field(text, field):
    with pytest.raises(ScenarioError, match=field.replace(".", r"\.")):
        validate(merge_yaml(load_scenario(SCENARIO), text))


def test_default_estimator_is_the_steady_state_filter():
    from acrobot_drake.loop.estimator import KalmanFilterSystem

    scenario = load_scenario("encoders")
    assert scenario.estimator.kind == "steady_state"
    scenario, built, _ = _run(dataclasses.replace(scenario, duration=0.05), controller="lqr")
    assert isinstance(built.loop.systems["kalman_filter"], KalmanFilterSystem)


def test_estimation_commands_gains_rebuild_the_logged_estimates():
    # swingup.estimation compares the EKF's gain with the steady-state filter's; the gains it computes must be
    # the ones the filter applied: with them, x̂_k = F(x̂_{k-1}, u_{k-1}) + L_k wrap(y_k - C F(...)) reproduces the
    # logged estimate (1 s of swing-up, mass term on as shipped). Same arithmetic up to the order of the
    # products: tolerance 1e-12 rad, rad/s.
    from acrobot_drake.loop.estimator import C_ANGLES
    from acrobot_drake.state import wrap_angle
    from acrobot_drake.swingup.estimation import ekf_gains, replay_ekf

    scenario = merge_yaml(load_scenario(SCENARIO), "{duration: 1.0}")
    assert scenario.estimator.estimate_masses
    scenario, _, trajectory = _run(scenario)
    x_hat, _ = replay_ekf(scenario, trajectory)
    np.testing.assert_array_equal(x_hat, trajectory.signals["x_hat"])
    gains = ekf_gains(scenario, trajectory)  # (K, 4, 2): the state rows of the filter's gain
    ekf = ExtendedKalmanFilter.for_scenario(scenario)
    cfg = scenario.estimator
    z, _ = ekf.replay(
        cfg.initial_estimate, initial_covariance(cfg.initial_std), trajectory.signals["y"], trajectory.u, full=True
    )
    y = trajectory.signals["y"]
    for k in range(1, len(x_hat)):
        prior, _ = ekf.propagate(z[k - 1], trajectory.u[k - 1])
        rebuilt = wrap_angles(prior[:4] + gains[k] @ wrap_angle(y[k] - C_ANGLES @ prior[:4]))
        np.testing.assert_allclose(rebuilt, x_hat[k], rtol=0, atol=1e-12)


def test_mass_estimating_ekf_identifies_link_2_heavier_and_its_log_replays_bit_for_bit():
    # estimate_masses: the mass scales are two more states of the filter. The plant's link 2 is 10% heavier
    # (model_error) and nothing tells the filter so; swinging, the readings do: measured 3 s into the swing-up
    # theta = [-6.5e-4, 0.0997] with posterior std ~1e-3. Tolerance 0.01 on each (a filter that did not learn
    # would be 0.1 off on theta_2), and the logged estimate is the offline replay's, bit for bit.
    scenario = merge_yaml(
        load_scenario(SCENARIO),
        "{duration: 3.0, model_error: {mass_scale: [1.0, 1.1]}, "
        "estimator: {estimate_masses: true, mass_walk_std: 1.0e-4}}",
    )
    scenario, _, trajectory = _run(scenario)
    ekf = ExtendedKalmanFilter.for_scenario(scenario)
    assert ekf.size == 6
    cfg = scenario.estimator
    x, P = ekf.replay(
        cfg.initial_estimate, initial_covariance(cfg.initial_std), trajectory.signals["y"], trajectory.u, full=True
    )
    np.testing.assert_array_equal(x[:, :4], trajectory.signals["x_hat"])
    np.testing.assert_allclose(x[-1, 4:], [0.0, 0.1], rtol=0, atol=0.01)
    assert np.sqrt(P[-1, 5, 5]) < 0.01  # and it knows it: the prior std was 0.1
    # Its prediction at theta = 0 is the plain filter's, and its theta columns are the mass sensitivity.
    plain = dataclasses.replace(ekf, estimate_masses=False)
    z, u = np.array([2.5, -3.0, 0.7, 6.0]), 2.0
    z_next, A = ekf.propagate(np.concatenate([z, [0.0, 0.0]]), u)
    x_plain, G = plain.propagate(z, u)
    np.testing.assert_array_equal(z_next[:4], x_plain)
    np.testing.assert_array_equal(A[:4, :4], G)
    np.testing.assert_array_equal(A[:4, 4:], plain.mass_sensitivity(z, u))
    np.testing.assert_array_equal(A[4:], np.hstack([np.zeros((2, 4)), np.eye(2)]))
