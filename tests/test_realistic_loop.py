"""The realistic loop on the nonlinear plant: encoders and the Kalman filter in the
diagram, the motor's saturation, delays, disturbances, model error, seeds."""

import dataclasses

import numpy as np
import pytest

from acrobot_drake.compare import run_comparison
from acrobot_drake.controllers import DiscreteController, Step, make_controller
from acrobot_drake.design import design_for
from acrobot_drake.loop import simulate
from acrobot_drake.loop.estimator import design_kalman
from acrobot_drake.loop.model_error import apply_model_error
from acrobot_drake.loop.sensors import quantise
from acrobot_drake.plant import make_plant
from acrobot_drake.scenario import (
    DisturbanceConfig,
    ModelErrorConfig,
    SensorConfig,
    TorquePulse,
    load_scenario,
)


def _kalman_of(scenario, design):
    cfg = scenario.estimator
    return design_kalman(
        model=design.model,
        process_noise_std=np.asarray(cfg.process_noise_std),
        measurement_noise_std=np.asarray(cfg.measurement_noise_std),
        delay_steps=scenario.sensors.delay_steps,
    )


def _replay(kalman, scenario, tr):
    """The filter re-run offline from the logged readings and applied torques."""
    memory = kalman.initial_memory(np.asarray(scenario.estimator.initial_estimate))
    out = np.empty_like(tr.x_hat)
    for k in range(tr.t.size):
        u_previous = tr.u[k - 1] if k > 0 else 0.0
        out[k] = memory = kalman.step(memory, tr.y[k], u_previous, first=k == 0)
    return out


class _Overdrive(DiscreteController):
    """Asks for twice the LQR's torque and ignores every limit."""

    def __init__(self, *, design, dt):
        super().__init__(dt=dt)
        self.design = design

    def _compute(self, context, x, discrete_state):
        return Step(-2.0 * float(self.design.K[0] @ x))


@pytest.mark.parametrize("delay_steps", [0, 1])
def test_controller_uses_the_estimate_of_t_k_and_the_filter_predicts_with_the_applied_torque(design, delay_steps):
    # A controller that ignores the 3 N*m limit (the motor clips it): the logged
    # estimate must equal the filter replayed offline from the logged readings
    # and the *applied* torque u_{k-1}, and the request must be -2 K x̂_k of
    # the same row (the estimate of t_k reaches the controller at t_k).
    sc = dataclasses.replace(
        load_scenario("encoders"),
        duration=0.5,
        torque_limit=3.0,
        sensors=dataclasses.replace(load_scenario("encoders").sensors, delay_steps=delay_steps),
    )
    unlimited = design_for(dataclasses.replace(sc, torque_limit=float("inf")))
    controller = _Overdrive(design=unlimited, dt=sc.dt)
    controller.set_name("overdrive")
    tr = simulate(scenario=sc, controller=controller)
    requested = -2.0 * (tr.x_hat @ design.K[0])
    assert np.abs(requested).max() > 3.5, "the request must exceed the motor for this test to bite"
    # 1e-9 N*m: rounding in the dot product only.
    np.testing.assert_allclose(tr.u, np.clip(requested, -3.0, 3.0), rtol=0, atol=1e-9)
    kalman = _kalman_of(sc, design)
    # Bit-level agreement up to rounding (same operations, 1e-12 rad or rad/s).
    np.testing.assert_allclose(_replay(kalman, sc, tr), tr.x_hat, rtol=0, atol=1e-12)
    # Replaying with the unsaturated request instead gives a different estimate.
    wrong = dataclasses.replace(tr, u=requested)
    assert np.abs(_replay(kalman, sc, wrong) - tr.x_hat).max() > 1e-4


def test_encoder_readings_are_quantised_angles_of_the_right_sample(design):
    # Noise off: a reading is the angle rounded to the nearest count, of t_k
    # (delay 0) or of t_{k-1} (delay 1; 0 before the first sample).
    base = load_scenario("encoders")
    for delay in (0, 1):
        sensors = SensorConfig(counts_per_revolution=4096, noise_std=0.0, delay_steps=delay)
        sc = dataclasses.replace(base, duration=0.3, controllers=["lqr"], sensors=sensors)
        tr = simulate(scenario=sc, controller=make_controller("lqr", design=design, scenario=sc))
        angles = tr.x[:, [0, 2]]
        expected = quantise(angles, 4096) if delay == 0 else np.vstack([np.zeros(2), quantise(angles[:-1], 4096)])
        np.testing.assert_array_equal(tr.y, expected)
        delta = 2 * np.pi / 4096
        counts = tr.y / delta
        np.testing.assert_allclose(counts, np.round(counts), rtol=0, atol=1e-9)
        if delay == 0:
            assert np.abs(tr.y - angles).max() <= delta / 2 + 1e-15


def test_lqg_control_law_and_computation_delay(design):
    # LQR on the estimate: u_k = -K x̂_k; with one period of computation delay
    # the plant gets u_k = -K x̂_{k-1} (and 0 on the first period).
    sc = dataclasses.replace(load_scenario("encoders"), duration=0.5, controllers=["lqr"])
    tr = simulate(scenario=sc, controller=make_controller("lqr", design=design, scenario=sc))
    np.testing.assert_allclose(tr.u, -(tr.x_hat @ design.K[0]), rtol=0, atol=1e-9)
    delayed = dataclasses.replace(sc, computation_delay=True)
    tr = simulate(scenario=delayed, controller=make_controller("lqr", design=design, scenario=delayed))
    assert tr.u[0] == 0.0
    np.testing.assert_allclose(tr.u[1:], -(tr.x_hat[:-1] @ design.K[0]), rtol=0, atol=1e-9)


def test_same_seed_same_logs_bit_for_bit_other_seed_other_noise(design):
    sc = dataclasses.replace(load_scenario("realistic"), duration=0.5, controllers=["lqr"])
    runs = [
        simulate(scenario=s, controller=make_controller("lqr", design=design, scenario=s))
        for s in (sc, sc, dataclasses.replace(sc, seed=sc.seed + 1))
    ]
    a, b, c = runs
    for field in ("x", "u", "x_hat", "y", "x_final"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field), err_msg=field)
    # Another seed: other readings from the first delayed sample on (each
    # reading differs by at least one count, so not by rounding).
    assert np.count_nonzero(np.any(a.y[1:] != c.y[1:], axis=1)) > 0.5 * (a.t.size - 1)
    assert np.abs(a.x - c.x).max() > 0


@pytest.mark.slow
@pytest.mark.parametrize("scenario_name", ["realistic", "torque-limited"])
def test_no_applied_torque_exceeds_the_limit_for_any_controller(scenario_name):
    sc = load_scenario(scenario_name)
    sc = dataclasses.replace(sc, duration=min(sc.duration, 3.0), controllers=["lqr", "mpc", "mpc_paper", "passive"])
    comparison = run_comparison(scenario=sc)
    for name, tr in comparison.trajectories.items():
        assert np.abs(tr.u).max() <= sc.torque_limit, (name, np.abs(tr.u).max())
    # The limit is reached, so the check is not vacuous.
    assert max(comparison.metrics[n]["torque_limit_fraction"] for n in ("lqr", "mpc", "mpc_paper")) > 0


@pytest.mark.slow
def test_push_mpc_recovers_where_saturated_lqr_falls():
    # The documented case (README, scenario `push`): a 3 N*m, 0.1 s push on
    # link 1 with a 4 N*m motor. The MPC plans around the limit and recovers;
    # the clipped LQR stays saturated and falls. Both are reported, no crash.
    comparison = run_comparison(scenario=dataclasses.replace(load_scenario("push"), controllers=["lqr", "mpc"]))
    m = comparison.metrics
    assert m["mpc"]["success"] is True and m["lqr"]["success"] is False
    assert m["mpc"]["fallbacks"] == 0
    lqr, mpc = comparison.trajectories["lqr"], comparison.trajectories["mpc"]
    # Identical before the push (t < 1 s): at rest upright both command 0.
    assert np.all(lqr.u[:100] == 0.0) and np.all(mpc.u[:100] == 0.0)
    assert np.abs(lqr.u - mpc.u).max() > 1.0


@pytest.mark.slow
def test_a_push_that_throws_the_acrobot_is_reported_as_failed():
    # No torque limit and a 0.2 s, 40 N*m push on link 2: the LQR loses the
    # acrobot; the run is reported as a failure, never raised.
    sc = dataclasses.replace(
        load_scenario("paper"),
        x0=[0.0, 0.0, 0.0, 0.0],
        controllers=["lqr"],
        disturbances=DisturbanceConfig(pulses=[TorquePulse(link=2, start=0.5, duration=0.2, torque=40.0)]),
    )
    m = run_comparison(scenario=sc).metrics["lqr"]
    assert m["success"] is False and m["stopped_at_s"] is None


def test_a_runaway_is_stopped_and_reported(design):
    # Link 2's centre of mass 10% nearer the elbow than the model: the
    # unlimited LQR destabilises the plant and chases it with torques of
    # ~1000 N*m. The run stops once a joint exceeds RUNAWAY_SPEED (measured:
    # at 1.38 s), keeps the steps completed, and reports failure.
    from acrobot_drake.loop import RUNAWAY_SPEED

    sc = dataclasses.replace(
        load_scenario("paper"), controllers=["lqr"], model_error=ModelErrorConfig(com_scale=[1.0, 0.9])
    )
    comparison = run_comparison(scenario=sc)
    tr, m = comparison.trajectories["lqr"], comparison.metrics["lqr"]
    assert m["success"] is False
    assert m["stopped_at_s"] is not None and tr.t[-1] <= m["stopped_at_s"] < sc.duration
    # One row per period completed before the stop (the stop falls between samples).
    assert tr.t.size == int(np.floor(m["stopped_at_s"] / sc.dt))
    assert np.abs(tr.x_final[[1, 3]]).max() <= 2 * RUNAWAY_SPEED  # stopped soon after crossing it
    assert np.abs(tr.x[:, [1, 3]]).max() <= RUNAWAY_SPEED  # every logged step was before the stop


@pytest.mark.parametrize("link, expected", [(1, [1.0, 0.0]), (2, [1.0, 1.0])])
def test_pulse_delivers_its_impulse_to_the_generalized_momentum(design, paper_model, link, expected):
    # Passive acrobot at rest upright (an equilibrium): a 5 N*m pulse on the link
    # for one period (0.01 s) changes the generalized momentum p = M(q) qdot by the
    # impulse times the link's Jacobian row: link 1 -> [1, 0] * 0.05, link 2 ->
    # [1, 1] * 0.05 N*m*s. Gravity acts on the small displacement during the pulse;
    # its share of p grows as duration^2 (0.7% measured for a 0.05 s pulse, so
    # ~0.03% at 0.01 s): 1e-3 relative allows for it and still catches a wrong
    # Jacobian row (an error of 100%).
    sc = dataclasses.replace(
        load_scenario("paper"),
        x0=[0.0, 0.0, 0.0, 0.0],
        duration=0.2,
        controllers=["passive"],
        disturbances=DisturbanceConfig(pulses=[TorquePulse(link=link, start=0.1, duration=0.01, torque=5.0)]),
    )
    tr = simulate(scenario=sc, controller=make_controller("passive", design=design, scenario=sc))
    assert np.all(tr.x[:11] == 0.0), "at rest until the pulse starts at t = 0.1 s"
    x = tr.x[11]  # t = 0.11 s, the pulse's end
    p = paper_model.M(x[2]) @ np.array([x[1], x[3]])
    np.testing.assert_allclose(p, 0.05 * np.array(expected), rtol=0, atol=1e-3 * 0.05)


def test_model_error_scales_the_simulated_plant_and_not_the_design(paper_model, urdf_parameters, design):
    # The perturbed plant's mass matrix and gravity forces equal the paper's
    # equations with the scaled parameters, at random states (1e-9, rounding).
    from conftest import PaperModel

    error = ModelErrorConfig(mass_scale=[1.1, 1.2], com_scale=[0.9, 1.05], inertia_scale=[1.3, 0.8])
    p = dict(urdf_parameters)
    for i, link in ((0, "1"), (1, "2")):
        p[f"m{link}"] *= error.mass_scale[i]
        p[f"Lc{link}"] *= error.com_scale[i]
        p[f"J{link}"] *= error.mass_scale[i] * error.inertia_scale[i]
    scaled = PaperModel(p)
    plant = make_plant()
    context = plant.CreateDefaultContext()
    apply_model_error(plant, context, error)
    rng = np.random.default_rng(4)
    for _ in range(20):
        q = rng.uniform(-np.pi, np.pi, 2)
        plant.SetPositions(context, q)
        np.testing.assert_allclose(plant.CalcMassMatrix(context), scaled.M(q[1]), rtol=0, atol=1e-9)
        np.testing.assert_allclose(plant.CalcGravityGeneralizedForces(context), -scaled.G(q), rtol=0, atol=1e-9)
    assert np.abs(scaled.M(0.3) - paper_model.M(0.3)).max() > 0.1  # really different
    # In simulate(): the passive perturbed plant conserves the perturbed energy
    # (to 1e-6 J, as the nominal passive test), not the nominal one.
    sc = dataclasses.replace(load_scenario("paper"), duration=1.0, controllers=["passive"], model_error=error)
    tr = simulate(scenario=sc, controller=make_controller("passive", design=design, scenario=sc))
    assert np.abs(scaled.energy(tr.x) - scaled.energy(tr.x[0])).max() < 1e-6
    assert np.abs(paper_model.energy(tr.x) - paper_model.energy(tr.x[0])).max() > 1e-2
    # The controllers are still designed on the nominal model.
    np.testing.assert_array_equal(design_for(sc).K, design.K)


def test_lqg_with_mpc_equals_lqg_with_lqr_without_quantisation():
    # MPC = LQR (unconstrained, DARE terminal cost) holds under output feedback
    # too: same seed, same noise, same filter. Without rounding to counts the
    # two closed loops stay equal to 1e-9 N*m (the MPC's first input matches
    # the LQR's to ~1e-12 per step, and the loop is smooth). With 4096 counts
    # a rounding-level difference can flip one reading by a count (README).
    sc = load_scenario("encoders")
    sc = dataclasses.replace(
        sc, duration=2.0, controllers=["lqr", "mpc"], sensors=dataclasses.replace(sc.sensors, counts_per_revolution=0)
    )
    runs = run_comparison(scenario=sc).trajectories
    assert np.abs(runs["lqr"].u - runs["mpc"].u).max() < 1e-9
    assert np.abs(runs["lqr"].x_hat - runs["mpc"].x_hat).max() < 1e-9
