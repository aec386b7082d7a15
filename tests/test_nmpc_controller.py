"""The ``nmpc`` controller kind in the project's closed loop: the limit, its memory in the Context,
bit-identical logs, the LQR limit near upright, the wrap of the angles, and the state where it
balances and clipped LQR and the linear MPC fall."""

import dataclasses

import numpy as np
import pytest
from logs_equal import assert_same_logs
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from acrobot_drake.checks import ScenarioError
from acrobot_drake.comparison import prepare, run_comparison
from acrobot_drake.controllers.nmpc import NmpcConfig, NmpcController, on_branch_of
from acrobot_drake.loop import build, run
from acrobot_drake.loop.closed_loop import add_closed_loop
from acrobot_drake.nmpc.rti import RtiMemory
from acrobot_drake.scenario import Scenario, validate

LIMIT = 3.0  # N*m
#: Along +q1 at 3 N*m: clipped LQR and the linear MPC fall from here, the NMPC balances
#: (measured with `compare --controllers lqr,mpc,nmpc --x0 0.026 0 0 0 --torque-limit 3`).
DEMO_X0 = [0.026, 0.0, 0.0, 0.0]


def _scenario(**changes) -> Scenario:
    base = dataclasses.replace(Scenario(), torque_limit=LIMIT, controllers=["nmpc"])
    return dataclasses.replace(base, **changes)


def _controller(**changes) -> tuple[Scenario, object, NmpcController]:
    sc, design, controllers = prepare(_scenario(**changes))
    return sc, design, controllers[sc.controllers[0]]


def test_the_controllers_own_torque_never_exceeds_the_limit_in_the_closed_loop():
    # The loop's Saturation clips whatever a controller asks, so the controller's own output is
    # logged here, before it. From 0.03 rad at 3 N*m the plan is at the limit on most of the
    # horizon and the applied torque sits at +-3 N*m for most of the first second: every
    # commanded |u| <= 3 N*m exactly (the step clips its certified plan's u_0, which is within
    # 1e-9 relative), and the limit is reached (else the check would be empty).
    sc, _, controller = _controller(x0=[0.03, 0.0, 0.0, 0.0], duration=1.0)
    builder = DiagramBuilder()
    loop = add_closed_loop(builder=builder, controller=controller, scenario=sc)
    commanded = LogVectorOutput(controller.GetOutputPort("u"), builder, publish_period=sc.dt)
    from pydrake.systems.analysis import Simulator

    from acrobot_drake.plant import set_public_state

    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    set_public_state(loop.plant, loop.plant.GetMyMutableContextFromRoot(context), sc.x0_array)
    simulator.AdvanceTo(sc.duration)
    u = commanded.FindLog(context).data()[0]
    assert u.size == sc.num_steps + 1
    assert np.all(np.abs(u) <= LIMIT)
    assert np.sum(np.abs(u) == LIMIT) > 20


def test_the_rti_memory_is_discrete_state_of_its_context():
    # A fresh Context holds no plan (cold start); one update writes exactly the memory the RTI
    # core returns for that state from a cold start (bit for bit: the same computation), and
    # leaves the input Context untouched.
    sc, _, controller = _controller(x0=[0.03, 0.0, 0.0, 0.0])
    context = controller.CreateDefaultContext()
    assert controller.memory(context) is None
    controller.get_input_port().FixValue(context, sc.x0_array)
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context)
    after = context.Clone()
    after.SetDiscreteState(updated)
    u, memory, info = controller.rti.step(sc.x0_array, None)
    np.testing.assert_array_equal(controller.memory(after).to_vector(), memory.to_vector())
    assert info["n_active"] > 10  # a plan held at the limit: the multipliers carry a working set
    np.testing.assert_array_equal(controller.memory(after).lam, memory.lam)
    assert updated.get_vector(0).get_value()[0] == u
    assert controller.memory(context) is None


def test_same_inputs_give_the_same_logs_and_one_diagram_reruns_from_fresh_contexts_bit_for_bit():
    # 0.6 s from 0.03 rad at 3 N*m: the plan is saturated and the QP's working set non-empty at
    # every step, so a memory leaking from one run into the next would change the first steps.
    sc = _scenario(x0=[0.03, 0.0, 0.0, 0.0], duration=0.6)
    first = run_comparison(scenario=sc).trajectories["nmpc"]
    again = run_comparison(scenario=sc).trajectories["nmpc"]
    assert_same_logs(first, again)
    sc, _, controllers = prepare(sc)
    built = build(scenario=sc, controller=controllers["nmpc"])
    one = run(built)
    elsewhere = run(built, x0=np.array([-0.02, 0.1, 0.01, 0.0]))
    two = run(built)
    assert_same_logs(one, two)
    assert_same_logs(one, first)
    assert not np.array_equal(elsewhere.u, one.u)
    # The counters are logged: QP iterations every step (> 0 once the limit binds), no reset.
    assert one.columns["rti"] == ("rti_qp_iterations", "rti_resets")
    assert np.all(one.signals["rti"][:, 1] == 0) and one.signals["rti"][:, 0].max() > 0


def test_near_upright_with_the_limit_inactive_the_first_input_tends_to_the_lqrs():
    # One update from a fresh Context at x = s d (d a fixed random unit direction): the limit is
    # inactive, so u -> -K0 x as s -> 0, K0 the NMPC's linear gain, plus a nonlinear part ~ s^2.
    # With h = dt the grid is the LQR's, and K0 differs from the scenario's DLQR (exact ZOH
    # model) only by RK4's discretisation error: the relative gap falls with s to a floor of
    # 1e-7 (measured 9.6e-5, 1.1e-6, 1.1e-7 at s = 1e-2, 1e-3, 1e-4).
    # With the default h = 0.02 s, P is the DARE on the coarser intervals and K0 is 0.26% from
    # the DLQR (measured 0.2643% at every s <= 1e-3): close, not equal.
    d = np.random.default_rng(3).normal(size=4)
    d /= np.linalg.norm(d)

    def gaps(config):
        _, design, controller = _controller(controller_configs={"nmpc": config})
        out = []
        for s in (1e-2, 1e-3, 1e-4):
            context = controller.CreateDefaultContext()
            controller.get_input_port().FixValue(context, s * d)
            updated = controller.EvalUniquePeriodicDiscreteUpdate(context)
            u = updated.get_vector(0).get_value()[0]
            u_lqr = -design.K[0] @ (s * d)
            assert abs(u) < LIMIT
            out.append(abs(u - u_lqr) / abs(u_lqr))
        return out

    fine = gaps(NmpcConfig(h=0.01))
    assert fine[0] > fine[1] > fine[2]
    assert fine[1] < 3e-6 and fine[2] < 5e-7
    coarse = gaps(NmpcConfig())
    assert all(1e-3 < g < 5e-3 for g in coarse)


def test_r_scale_weights_the_plans_input_and_the_limit_near_upright_is_that_weights_lqr():
    # With h = dt and r_scale = 10 the NMPC plans with R' = 10 R: near upright its first input
    # tends to the DLQR designed with (Q, 10 R) on the exact ZOH model (the gap is RK4's
    # discretisation error, measured 1.1e-6 relative at s = 1e-3 with r_scale 1, so 1e-5), and is
    # far from the scenario's own DLQR (Q, R): the two gains differ by ~20% here, so a field that
    # did not reach the plan fails the first check.
    from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

    from acrobot_drake.linearization import discretize, linearize_upright

    _, design, controller = _controller(controller_configs={"nmpc": NmpcConfig(h=0.01, r_scale=10.0)})
    assert controller.rti.R == 10.0 * float(design.R[0, 0])
    A, B = linearize_upright()
    Ad, Bd = discretize(A, B, 0.01)
    K10, _ = DiscreteTimeLinearQuadraticRegulator(Ad, Bd, design.Q, 10.0 * design.R)
    x = 1e-3 * np.array([0.6, -0.3, -0.5, 0.55])
    context = controller.CreateDefaultContext()
    controller.get_input_port().FixValue(context, x)
    u = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()[0]
    u10, u1 = -K10[0] @ x, -design.K[0] @ x
    assert abs(u - u10) <= 1e-5 * abs(u10)
    assert abs(u - u1) > 0.05 * abs(u1)


def test_delay_compensation_plans_from_the_state_one_period_ahead_under_the_last_torque():
    # Two updates of a Context: the second reads the torque the first computed (held in the
    # controller's u state, the one a delayed loop is applying now) and plans from
    # RK4(x, u_previous, dt), the model one period ahead: its torque equals the core's step from
    # that state and the first plan's memory, bit for bit, and differs from planning from x
    # itself by more than 1e-3 N*m (else the check could not tell them apart).
    _, _, controller = _controller(controller_configs={"nmpc": NmpcConfig(delay_compensation=True)})
    rti = controller.rti
    x = np.array([0.002, 0.01, -0.004, 0.02])  # u 2.22 then 1.80 N*m (2.17 from x itself): unsaturated
    context = controller.CreateDefaultContext()
    controller.get_input_port().FixValue(context, x)
    first = controller.EvalUniquePeriodicDiscreteUpdate(context)
    u0 = first.get_vector(0).get_value()[0]
    # First update: nothing computed yet, the held torque is 0.
    u_ref, memory, _ = rti.step(rti.model.rk4_step(x, 0.0, rti.dt), None)
    assert u0 == u_ref
    context.SetDiscreteState(first)
    u1 = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(0).get_value()[0]
    ahead = rti.model.rk4_step(x, u0, rti.dt)
    u1_ref, _, _ = rti.step(ahead, on_branch_of(memory, ahead))
    assert u1 == u1_ref
    u1_plain, _, _ = rti.step(x, on_branch_of(memory, x))
    assert abs(u1 - u1_plain) > 1e-3


@pytest.mark.slow
def test_with_a_one_period_delay_the_compensating_nmpc_balances_where_the_plain_one_falls():
    # From [0, 0, 0.06, 0] at 3 N*m with the torque applied one period late (measured with
    # examples/nmpc-robustness-delay.yaml): the NMPC planning from the measurement falls, the one
    # planning from the state one period ahead balances.
    configs = {"nmpc_delay": NmpcConfig(delay_compensation=True)}
    sc = _scenario(
        x0=[0.0, 0.0, 0.06, 0.0],
        computation_delay=True,
        controllers=["nmpc", "nmpc_delay"],
        controller_configs=configs,
    )
    metrics = run_comparison(scenario=sc).metrics
    assert not metrics["nmpc"]["success"]
    assert metrics["nmpc_delay"]["success"]


def test_a_plan_across_the_wrap_is_moved_by_whole_turns_with_its_dynamics_unchanged():
    # The controller sees q1 wrapped to [-pi, pi]: a plan predicted to q1 = pi - 0.01 meets a
    # measurement of -pi + 0.02. Moved by -2 pi in q1 (q2 not), node 0 is within pi of x, and the
    # RK4 defects of the plan are unchanged (the dynamics are 2 pi periodic in the angles): to
    # rounding of angles ~ 3 (1e-12).
    _, _, controller = _controller()
    rti = controller.rti
    x_plan = np.array([np.pi - 0.01, 0.5, 0.2, -0.3])
    memory = rti.lqr_rollout(x_plan)
    x = np.array([-np.pi + 0.02, 0.5, 0.2, -0.3])
    moved = on_branch_of(memory, x)
    assert np.all(np.abs(moved.X[0] - x) < np.pi)
    np.testing.assert_array_equal(moved.X[:, 0], memory.X[:, 0] - 2 * np.pi)
    np.testing.assert_array_equal(moved.X[:, 1:], memory.X[:, 1:])

    def defects(m: RtiMemory) -> np.ndarray:
        F, _ = rti.model.rk4_step_and_jacobians(m.X[:-1], m.U, rti.intervals)
        return F - m.X[1:]

    np.testing.assert_allclose(defects(moved), defects(memory), rtol=0, atol=1e-12)
    assert on_branch_of(memory, x_plan) is memory  # already on x's branch: untouched
    assert on_branch_of(None, x) is None


def test_validation_names_the_field():
    for config, field in (
        (NmpcConfig(h=0.005), "h"),
        (NmpcConfig(horizon=1), "horizon"),
        (NmpcConfig(r_scale=0.0), "r_scale"),
        (NmpcConfig(r_scale=float("nan")), "r_scale"),
        (NmpcConfig(sqp_iterations=0), "sqp_iterations"),
        (NmpcConfig(sqp_iterations=6), "sqp_iterations"),
        (NmpcConfig(sqp_iterations=1.5), "sqp_iterations"),
        (NmpcConfig(delay_compensation=1), "delay_compensation"),
    ):
        sc = _scenario(controllers=["nmpc_x"], controller_configs={"nmpc_x": config})
        with pytest.raises(ScenarioError, match=rf"controller_configs\.nmpc_x\.{field}\b"):
            validate(sc)


@pytest.mark.slow
def test_it_balances_at_3_nm_from_a_state_where_clipped_lqr_and_the_linear_mpc_fall():
    # The demo of docs/nmpc.md: from q1 = 0.026 rad at 3 N*m (5 s, the project's plant and loop)
    # clipped LQR and the linear MPC (N = 200, DARE terminal cost) swing down (|q| reaches ~3.1
    # rad), the NMPC balances with no fallback (measured: |x(T)| 1e-4, |q1| <= 0.19 rad).
    sc = dataclasses.replace(_scenario(x0=DEMO_X0), controllers=["lqr", "mpc", "nmpc"])
    comparison = run_comparison(scenario=sc)
    metrics = comparison.metrics
    assert metrics["nmpc"]["success"] and metrics["nmpc"]["fallbacks"] == 0
    assert np.abs(comparison.trajectories["nmpc"].x[:, 0]).max() < 0.3
    for name in ("lqr", "mpc"):
        assert not metrics[name]["success"]
        assert np.abs(comparison.trajectories[name].x[:, 0]).max() > 2.0


@pytest.mark.slow
def test_the_benchmark_section_replays_the_loop_exactly_and_agrees_with_the_converged_nlp():
    # 0.4 s from the paper's x0 at 3 N*m (saturated at the start): the bench replays the loop's
    # steps with the controller's own step function, so its inputs equal the logged ones exactly;
    # at the reference steps (0, 1, 10, 30) the RTI's first input is within 1e-3 N*m of IPOPT's
    # converged NLP (measured: 3e-8 at saturated steps, IPOPT's interior offset, 2.2e-4 at step
    # 10, mid-manoeuvre, where the RTI's plan is one Gauss-Newton step from the optimum).
    from acrobot_drake.bench.nmpc import nmpc_section

    sc, design, _ = prepare(_scenario(duration=0.4))
    section = nmpc_section(scenario=sc, design=design, repeats=1, log=lambda m: None)
    assert section["replay_max_abs_du_vs_loop_Nm"] == 0.0
    assert section["resets"] == 0 == section["loop_fallbacks"]
    rows = section["reference"]
    assert [r["step"] for r in rows] == [0, 1, 10, 30]
    assert all(r["reference_solved"] for r in rows)
    assert max(r["abs_du_Nm"] for r in rows) <= 1e-3
    assert any(abs(r["u_rti_Nm"]) == LIMIT for r in rows)  # the limit binds at some of them
