"""The ``mpc`` controller with its default ``exact`` formulation (acrobot_drake.qp.exact): the warm working set in
the Context, no fallbacks on hard closed loops, and the closed loop at 2.5 N*m against the same loop with the
reference solve (acrobot_drake.qp.ReferenceMpcProblem) as the controller's solver. No timing here."""

import dataclasses
import logging

import numpy as np
import pytest

from acrobot_drake.bench.state_sets import closed_loop_states, pushed_sequence
from acrobot_drake.controllers import make_controller
from acrobot_drake.controllers.mpc import MpcConfig, MpcController
from acrobot_drake.design import design_for
from acrobot_drake.loop import simulate
from acrobot_drake.qp import ExactMpcQp, MpcProblem, ReferenceMpcProblem, make_mpc_problem
from acrobot_drake.qp.exact import qp_arrays_from_program

N = 200


def _exact_controller(design, dt):
    return MpcController(design=design, dt=dt, horizon=N, terminal_cost="dare", solver="clarabel")


def _step(controller, context, x):
    """One periodic update from ``context`` at state x: (u N*m, fallback flag, the new discrete state)."""
    controller.get_input_port(0).FixValue(context, x)
    values = controller.EvalUniquePeriodicDiscreteUpdate(context)
    u = values.get_vector(0).GetAtIndex(0)
    fallback = values.get_vector(2).GetAtIndex(0)
    return u, fallback, values


def test_exact_is_the_default_and_reads_its_data_from_the_program(scenario):
    # The default config builds the exact solver, and its arrays are the ones the sparse MathematicalProgram
    # holds (read back from the program's bindings, not from the design): bit for bit for Ad, Bd, Q, R, S, the
    # limit and N, since make_mpc_problem reads the same program.
    assert MpcConfig().formulation == "exact"
    sc = dataclasses.replace(scenario, torque_limit=3.0)
    design = design_for(sc)
    controller = make_controller("mpc", design=design, scenario=sc)
    qp = controller.problem
    assert isinstance(qp, ExactMpcQp)
    data = qp_arrays_from_program(MpcProblem(design=design, horizon=N))
    assert np.array_equal(qp.A, data["Ad"]) and np.array_equal(qp.B, data["Bd"][:, 0])
    assert np.array_equal(qp.Q, data["Q"]) and np.array_equal(qp.S, data["S"])
    assert qp.limit == 3.0 and qp.horizon == N
    # N = 1 (the program then holds no Ad in a constraint; read at N = 2): the one-step QP's optimum is the
    # clipped LQR input, as a 1-D convex quadratic's minimiser clipped to an interval is (1e-12 N*m: rounding).
    one = make_mpc_problem(design=design, horizon=1, terminal_cost="dare", solver="clarabel", formulation="exact")
    for x in (np.array([0.3, 0.0, 0.1, 0.0]), np.array([0.001, 0.0, 0.0, 0.01])):
        U, _, info = one.solve(x)
        assert not info.fallback
        assert abs(U[0] - design.saturated_lqr(x)) <= 1e-12


def test_warm_context_equals_a_fresh_one(scenario):
    # Controller level: along 1.5 s of the 3 N*m closed loop, with 6 pushes of the state (the warm start then no
    # longer fits), each step computed from the previous step's Context (warm working set) equals the step
    # computed from a fresh Context (cold) at the same state to 1e-9 N*m: one strictly convex QP, the warm
    # start changes the path only (the two plans differ by rounding). The working set must be non-empty on some
    # steps, or the warm start would not be exercised.
    sc = dataclasses.replace(scenario, torque_limit=3.0)
    design = design_for(sc)
    controller = _exact_controller(design, sc.dt)
    states, _ = pushed_sequence(closed_loop_states(3.0, 1.5), np.random.default_rng(2), pushes=6)
    warm = controller.CreateDefaultContext()
    held_steps = 0
    for x in states:
        u_warm, fallback_warm, values = _step(controller, warm, x)
        u_cold, fallback_cold, _ = _step(controller, controller.CreateDefaultContext(), x)
        assert fallback_warm == 0.0 and fallback_cold == 0.0
        assert abs(u_warm - u_cold) <= 1e-9, x
        warm.SetDiscreteState(values)
        held_steps += int(np.any(warm.get_discrete_state(3).get_value() != 0))
    assert held_steps >= 20


@pytest.mark.parametrize("limit", [2.5, 3.0])
def test_zero_fallbacks_on_hard_closed_loops(scenario, limit):
    # The paper's x0 at 2.5 N*m: the MPC loses the acrobot (it falls and spins; the linear MPC's plans then
    # saturate over the whole horizon), the old active-set MPC fell back on 356 of 500 steps. At 3 N*m it
    # saturates for ~0.8 s, then balances. With the exact formulation: no fallback on any step, every torque
    # within the limit.
    sc = dataclasses.replace(scenario, torque_limit=limit)
    design = design_for(sc)
    run = simulate(scenario=sc, controller=make_controller("mpc", design=design, scenario=sc))
    assert not run.fallback.any()
    assert np.abs(run.u).max() <= limit
    assert (np.abs(run.u) >= limit - 1e-9).sum() >= 40, "the limit was not active for long"
    if limit == 2.5:
        assert np.abs(run.x[:, 0]).max() > 1.0, "expected the 2.5 N*m loop to fall"


class _RecordingReference:
    """The reference solve as the controller's solver, recording per step whether its plan was polished and
    certified (then exact to ~1e-7 N*m or better) or Clarabel's raw plan."""

    def __init__(self, design):
        self._problem = ReferenceMpcProblem(design=design, horizon=N)
        self.horizon = N
        self.certified = []

    def solve(self, x0):
        U = self._problem.solve(x0)
        self.certified.append(U is not None and self._problem.last_polished)
        return U


@pytest.mark.slow
def test_closed_loop_at_2_5_Nm_equals_the_reference_in_the_loop(scenario):
    # The paper's x0 at 2.5 N*m, 5 s, once with the exact MPC and once with the reference solve (tight Clarabel,
    # polished, certified) as the controller's solver. The reference is the less accurate side here: from step
    # 27 on (measured; the plan saturates over the rest of the horizon) its polish does not certify on most
    # steps and Clarabel stops short (InsufficientProgress), so the reference controller falls back to
    # saturated LQR on 441 of 500 steps (measured) and its loop is no longer an MPC's. So:
    # (a) the two loops are the same run up to the reference's first uncertified step (which must come after
    #     the limit was active, >= 20 steps in): torques to 1e-6 N*m (the project's exactness bound; measured
    #     6e-11) and states to 1e-8 rad, rad/s (the integrator's error control amplifies the torque difference);
    # (b) over the whole exact run, at every state the exact loop visited, wherever the reference certifies its
    #     plan, the two first inputs agree to 1e-6 N*m; the reference must certify on the saturated start and on
    #     some of the fallen states for (b) to mean anything (>= 40 states).
    logging.getLogger("drake").setLevel(logging.WARNING)
    sc = dataclasses.replace(scenario, torque_limit=2.5)
    design = design_for(sc)
    exact = simulate(scenario=sc, controller=make_controller("mpc", design=design, scenario=sc))
    recording = _RecordingReference(design)
    controller = MpcController(
        design=design, dt=sc.dt, horizon=N, terminal_cost="dare", solver="clarabel", problem=recording
    )
    controller.set_name("mpc")
    ref = simulate(scenario=sc, controller=controller)
    assert not exact.fallback.any()
    certified = np.asarray(recording.certified)
    first = int(np.argmin(certified)) if not certified.all() else len(certified)
    assert first >= 20
    assert (np.abs(exact.u[:first]) >= 2.5 - 1e-9).sum() >= 10, "the limit was not active before the comparison ended"
    assert np.abs(exact.u[:first] - ref.u[:first]).max() <= 1e-6
    assert np.abs(exact.x[: first + 1] - ref.x[: first + 1]).max() <= 1e-8
    # (b): the reference solved afresh at each state of the exact run. Where the two first inputs differ by more
    # than 1e-6 N*m (measured: 1 state of 500, 1.9e-6 N*m, the acrobot spinning at 4.8 s), the reference is the
    # less accurate side: both plans have the same working set, the exact plan's relative stationarity residual
    # is the smaller (measured 6e-17 against 5e-9) and its cost, by a plain rollout, is lower.
    qp = make_controller("mpc", design=design, scenario=sc).problem
    reference = ReferenceMpcProblem(design=design, horizon=N)
    compared, worse_reference = 0, 0
    for x in exact.x[: len(exact.u)]:
        U_ref = reference.solve(x)
        if U_ref is None or not reference.last_polished:
            continue
        compared += 1
        U, working, info = qp.solve(x)
        assert not info.fallback and qp.certified(qp.kkt(x, U, working))
        if abs(U[0] - U_ref[0]) <= 1e-6:
            continue
        worse_reference += 1
        ref_working = np.where(U_ref >= 2.5 - 1e-9, 1, np.where(U_ref <= -2.5 + 1e-9, -1, 0)).astype(np.int8)
        assert np.array_equal(ref_working, working)
        assert qp.kkt(x, U, working)[1] < qp.kkt(x, U_ref, ref_working)[1]
        assert _cost(design, x, U) < _cost(design, x, U_ref)
    assert compared >= 40
    assert worse_reference <= 5


def _cost(design, x0, U):
    """The QP's cost less x0^T S x0, over (R + Bd^T S Bd): sum (u_k + K x_k)^2, by a plain rollout."""
    x, total = np.array(x0, float), 0.0
    for u in U:
        total += (u + design.K[0] @ x) ** 2
        x = design.model.Ad @ x + design.model.Bd[:, 0] * u
    return total
