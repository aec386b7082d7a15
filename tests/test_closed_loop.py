"""Facts read from the logs of closed-loop runs on the nonlinear plant."""

import dataclasses

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from acrobot_drake.compare import run_comparison
from acrobot_drake.controllers import DiscreteController, Step, make_controller
from acrobot_drake.loop import add_closed_loop, read_trajectory, simulate
from acrobot_drake.plant import set_public_state
from acrobot_drake.scenario import merge_yaml


def test_logs_start_at_x0_with_one_row_per_period(paper_runs, scenario):
    for name, tr in paper_runs.trajectories.items():
        assert tr.t.size == scenario.num_steps == 500, name
        np.testing.assert_allclose(tr.t, 0.01 * np.arange(500), rtol=0, atol=1e-12)
        np.testing.assert_array_equal(tr.x[0], scenario.x0_array, err_msg=name)


def test_lqr_log_satisfies_u_equals_minus_K_x_at_every_step(paper_runs, design):
    # Catches an off-by-one between the state and torque logs (a logger sees
    # the state before the discrete update at the same instant): with the wrong
    # alignment the residual is ~0.9 N*m at the second step. 1e-9 N*m allows
    # rounding in the dot product only.
    tr = paper_runs.trajectories["lqr"]
    residual = np.abs(tr.u - (-(tr.x @ design.K[0])))
    assert residual.max() < 1e-9, f"max |u_k + K x_k| = {residual.max():.3g} at step {residual.argmax()}"


def test_torque_is_held_constant_over_each_period(scenario, design):
    # A second logger samples the controller output 4 times per period (at
    # t = j dt/4): every sample in (t_k, t_{k+1}] must equal u_k exactly (the
    # value is discrete state, not recomputed).
    sc = dataclasses.replace(scenario, duration=0.5)
    builder = DiagramBuilder()
    loop = add_closed_loop(builder=builder, controller=make_controller("lqr", design=design, scenario=sc), scenario=sc)
    fine = LogVectorOutput(loop.controller.GetOutputPort("u"), builder, publish_period=sc.dt / 4)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(sc.integrator_accuracy)
    context = simulator.get_mutable_context()
    set_public_state(loop.plant, loop.plant.GetMyMutableContextFromRoot(context), sc.x0_array)
    simulator.AdvanceTo(sc.num_steps * sc.dt)
    tr = read_trajectory(loop, context, num_steps=sc.num_steps)
    log = fine.FindLog(context)
    times, values = log.sample_times(), log.data()[0]
    # A publish at t sees the value held since the last update strictly before t
    # (the update at t itself runs after the publish).
    for t, v in zip(times, values, strict=True):
        k = int(np.ceil(t / sc.dt - 1e-9)) - 1
        if k < 0:
            continue
        assert v == tr.u[k], (t, v, tr.u[k])
    assert len(np.unique(values[1:])) > 10  # u really changes between periods


def test_lqr_and_mpc_reach_below_1e_3_by_5_s(paper_runs):
    for name in ("lqr", "mpc"):
        tr = paper_runs.trajectories[name]
        assert np.linalg.norm(tr.x_final) < 1e-3, (name, tr.x_final)
        assert np.linalg.norm(tr.x[-1]) < 1e-3, (name, tr.x[-1])


def test_unconstrained_mpc_closed_loop_equals_lqr(paper_runs):
    # No active constraint and the DARE terminal cost: MPC = LQR at every step
    # (first-input agreement 1e-6 N*m per step, see test_mpc), so the logged
    # trajectories agree to the same order.
    lqr, mpc = paper_runs.trajectories["lqr"], paper_runs.trajectories["mpc"]
    assert np.abs(lqr.u - mpc.u).max() < 1e-6
    assert np.abs(lqr.x - mpc.x).max() < 1e-6
    assert paper_runs.metrics["mpc"]["fallbacks"] == 0


def test_passive_frictionless_plant_conserves_energy(paper_runs, paper_model):
    # u = 0 and no damping: E = T + V is constant while the acrobot falls and
    # swings (|q2dot| reaches ~20 rad/s). The drift measured with integrator
    # accuracy 1e-8 is ~3e-8 J on E ~ 24.5 J; 1e-6 J leaves a 30x margin and
    # is still 1e-4 of the energy the links exchange.
    tr = paper_runs.trajectories["passive"]
    assert np.all(tr.u == 0.0)
    energy = paper_model.energy(tr.x)
    assert np.abs(tr.x[:, 3]).max() > 10.0  # it really moved
    drift = np.abs(energy - energy[0]).max()
    assert drift < 1e-6, f"energy drift {drift:.3g} J"


class _AlwaysFails(DiscreteController):
    """Its solve always fails; its fallback policy (its own) is the saturated LQR."""

    solves_optimisation = True

    def __init__(self, *, design, dt):
        super().__init__(dt=dt)
        self._design = design

    def _compute(self, context, x, discrete_state):
        return Step(self._design.saturated_lqr(x), fallback=True)


def test_fallback_steps_are_logged_and_counted_with_the_policy_torque(scenario, design):
    sc = dataclasses.replace(scenario, duration=0.3, torque_limit=4.0)
    limited = dataclasses.replace(design, torque_limit=4.0)
    controller = _AlwaysFails(design=limited, dt=sc.dt)
    controller.set_name("always_fails")
    tr = simulate(scenario=sc, controller=controller)
    assert tr.fallback.all() and tr.fallback.size == 30
    expected = np.clip(-(tr.x @ design.K[0]), -4.0, 4.0)
    np.testing.assert_allclose(tr.u, expected, rtol=0, atol=1e-12)
    assert np.abs(tr.u).max() == 4.0  # the clip was active at the start


@pytest.mark.slow
def test_torque_limited_runs_respect_the_limit_and_mpc_beats_saturated_lqr(scenario):
    # With |u| <= 3 N*m (the LQR wants 5.5 N*m at t = 0) both balance, the
    # MPC's constrained plan costs less than clipped LQR (measured here 888 vs
    # 1720; asserted only as "less").
    comparison = run_comparison(
        scenario=dataclasses.replace(scenario, torque_limit=3.0, controllers=["lqr", "mpc", "mpc_paper"])
    )
    for name, tr in comparison.trajectories.items():
        assert np.abs(tr.u).max() <= 3.0, name
    m = comparison.metrics
    assert m["mpc"]["fallbacks"] == 0
    assert m["mpc"]["cost"] < m["lqr"]["cost"]
    assert m["mpc"]["final_state_norm"] < 1e-3


@pytest.mark.parametrize("name", ["lqr", "mpc", "mpc_paper"])
def test_same_scenario_gives_the_same_logs_bit_for_bit(scenario, design, name):
    sc = dataclasses.replace(scenario, duration=0.5)
    a = simulate(scenario=sc, controller=make_controller(name, design=design, scenario=sc))
    b = simulate(scenario=sc, controller=make_controller(name, design=design, scenario=sc))
    np.testing.assert_array_equal(a.x, b.x)
    np.testing.assert_array_equal(a.u, b.u)


def test_the_default_integrator_is_closer_to_a_converged_run_than_drakes_default(scenario):
    # The clipped LQR at 3 N*m (saturated for 0.8 s) with the default
    # Dormand-Prince 5(4) at 1e-11, Drake's default Runge-Kutta 3 at 1e-8 (the
    # project's integrator before), and Dormand-Prince at 1e-12 as reference.
    # Measured: default 1.3e-8 rad from the reference, Runge-Kutta 3 3.6e-7 rad;
    # asserted: within 5e-8 (a margin of 4) and ten times closer.
    def run(text):
        return run_comparison(
            scenario=merge_yaml(scenario, "{controllers: [lqr], torque_limit: 3.0, duration: 2.0, " + text + "}")
        ).trajectories["lqr"]

    reference = run("integrator_accuracy: 1.0e-12")
    default = run("integrator: runge_kutta5")
    rk3 = run("integrator: runge_kutta3, integrator_accuracy: 1.0e-8")
    error_default = np.abs(default.x - reference.x).max()
    error_rk3 = np.abs(rk3.x - reference.x).max()
    assert error_default < 5e-8 and error_default < error_rk3 / 10, (error_default, error_rk3)
