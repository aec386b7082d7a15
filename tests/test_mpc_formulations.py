"""The three MPC formulations solve one QP: each agrees with a tight-tolerance
reference solve on constrained and unconstrained states, the active-set one to
1e-6 N*m, and its reformulation rests on an identity checked here directly."""

import dataclasses

import numpy as np
import pytest

from acrobot_drake.controllers import make_controller
from acrobot_drake.controllers.mpc import MpcController
from acrobot_drake.loop import simulate
from acrobot_drake.qp import ActiveSetMpcProblem, MpcProblem, NaiveMpcProblem, ReferenceMpcProblem

LIMIT = 3.0  # N*m: from the paper's x0 the motor saturates for ~0.8 s at this limit.
N = 200


@pytest.fixture(scope="module")
def limited(design):
    return dataclasses.replace(design, torque_limit=LIMIT)


@pytest.fixture(scope="module")
def states(scenario, limited):
    """States the MPC meets in closed loop under the limit (every 5th of 1.5 s,
    which covers the saturated start and the unsaturated approach), plus random
    states near upright, some of whose plans saturate for most of the horizon."""
    sc = dataclasses.replace(scenario, torque_limit=LIMIT, duration=1.5)
    run = simulate(scenario=sc, controller=make_controller("mpc", design=limited, scenario=sc))
    rng = np.random.default_rng(3)
    near = rng.normal(size=(6, 4)) * [0.02, 0.05, 0.02, 0.1]
    return np.vstack([run.x[::5], near])


CLOSED_LOOP = slice(0, 30)  # the rows of ``states`` that come from the closed loop


@pytest.fixture(scope="module")
def reference(limited, states):
    """The reference solve per state: Clarabel at 1e-12 on the sparse (x, u)
    program, its active set polished by an exact KKT solve (SciPy) and checked."""
    problem = ReferenceMpcProblem(design=limited, horizon=N)
    plans = []
    for x in states:
        U = problem.solve(x)
        assert U is not None and problem.last_polished, f"reference failed at {x}: {problem.last_status}"
        plans.append(U)
    return np.array(plans)


def test_the_states_exercise_the_limit_and_the_interior(reference):
    # Otherwise the agreement tests below would prove nothing about constraints.
    saturated = np.abs(reference) > LIMIT - 1e-6
    assert saturated[:, 0].sum() >= 5, "too few states whose first input saturates"
    assert (saturated.sum(axis=1) >= 20).any(), "no state whose plan saturates for long"
    assert (~saturated.any(axis=1)).sum() >= 5, "too few unconstrained states"


def test_active_set_matches_the_reference_to_1e_6_on_every_state(limited, states, reference):
    # The project's exactness bound, 1e-6 N*m, on the whole plan. Both sides are exact
    # KKT solutions in different variables; measured agreement ~1e-9 or better.
    problem = ActiveSetMpcProblem(design=limited, horizon=N)
    for j, (x, U_ref) in enumerate(zip(states, reference, strict=True)):
        before = problem.safeguard_solves
        U = problem.solve(x, problem.last_working)  # warm-started from the previous state, as in closed loop
        assert U is not None, problem.last_status
        if j < CLOSED_LOOP.stop:
            # States of the closed loop never need the safeguard.
            assert problem.safeguard_solves == before, problem.last_status
        err = np.abs(U - U_ref).max()
        assert err <= 1e-6, f"max |u - u_ref| = {err:.3g} N*m over the plan at x0 = {x}"
        assert np.abs(U).max() <= LIMIT * (1 + 1e-9)


@pytest.mark.parametrize("cls", [MpcProblem, NaiveMpcProblem])
def test_sparse_and_naive_match_the_reference_to_their_solver_tolerance(limited, states, reference, cls):
    # Clarabel's default tolerances (1e-8 relative on the cost) leave up to
    # ~2e-5 N*m in the first input here; 1e-4 N*m bounds that with margin.
    # (The tight, unpolished Clarabel solve still errs by ~1e-6 N*m at states
    # whose first input is barely saturated, which is why the reference polishes.)
    problem = cls(design=limited, horizon=N, solver="clarabel")
    for x, U_ref in zip(states[::3], reference[::3], strict=True):
        U = problem.solve(x)
        assert U is not None, problem.last_status
        assert abs(U[0] - U_ref[0]) <= 1e-4


def test_pre_stabilised_cost_identity(limited):
    # For ANY inputs u_k = -K x_k + v_k, the MPC cost equals
    # x0' S x0 + (R + Bd' S Bd) sum v_k^2 (the reformulation's premise).
    # Relative 1e-9: S satisfies the DARE to ~1e-12 relative; the sums are ~1e3.
    Ad, Bd, Q, S, K = limited.model.Ad, limited.model.Bd, limited.Q, limited.S, limited.K
    R = float(limited.R[0, 0])
    weight = R + float(Bd[:, 0] @ S @ Bd[:, 0])
    rng = np.random.default_rng(8)
    for _ in range(5):
        x0, v = rng.normal(size=4) * 0.05, rng.normal(size=N)
        x, cost = x0.copy(), 0.0
        for k in range(N):
            u = -(K @ x)[0] + v[k]
            cost += x @ Q @ x + R * u * u
            x = Ad @ x + Bd[:, 0] * u
        cost += x @ S @ x
        identity = x0 @ S @ x0 + weight * (v @ v)
        assert cost == pytest.approx(identity, rel=1e-9)


def test_active_set_plan_is_the_lqr_plan_without_a_limit(design):
    # torque_limit = inf: the program has no constraint, v = 0, u_k = -K (Ad - Bd K)^k x0.
    problem = ActiveSetMpcProblem(design=design, horizon=N)
    closed = design.model.Ad - design.model.Bd @ design.K
    x0 = np.array([0.05, -0.1, 0.02, 0.3])
    x, expected = x0.copy(), []
    for _ in range(N):
        expected.append(-(design.K @ x)[0])
        x = closed @ x
    # 1e-12 N*m: the same products in another order (rounding only).
    assert np.abs(problem.solve(x0) - expected).max() <= 1e-12


def test_warm_start_changes_the_work_not_the_answer(limited, states):
    warm, cold = ActiveSetMpcProblem(design=limited, horizon=N), ActiveSetMpcProblem(design=limited, horizon=N)
    iterations_warm, iterations_cold = [], []
    for x in states:
        U_warm = warm.solve(x, warm.last_working)
        iterations_warm.append(warm.last_iterations)
        U_cold = cold.solve(x)  # no working set: a cold start
        iterations_cold.append(cold.last_iterations)
        # Both end at the QP's unique minimiser. 1e-8 N*m: the two may take
        # different paths to it (a warm start can reach a plan that a cold
        # start hands to the safeguard solve, or end on a working set with an
        # extra step sitting exactly at the limit); measured <= 2e-9.
        assert np.abs(U_warm - U_cold).max() <= 1e-8
    assert sum(iterations_warm) <= sum(iterations_cold)


def test_safeguard_solve_takes_over_when_the_active_set_gives_up(limited, states, reference):
    # One active-set iteration allowed: a cold start on a long-saturated state
    # cannot finish in one, so the safeguard (Clarabel, polished) answers, and
    # still to 1e-6.
    i = int(np.argmax((np.abs(reference) > LIMIT - 1e-6).sum(axis=1)))
    problem = ActiveSetMpcProblem(design=limited, horizon=N, max_iterations=1)
    U = problem.solve(states[i] * 1.5)  # beyond the shifted-LQR guess
    ref = ReferenceMpcProblem(design=limited, horizon=N).solve(states[i] * 1.5)
    assert problem.safeguard_solves == 1
    assert np.abs(U - ref).max() <= 1e-6


@pytest.mark.slow
def test_closed_loop_active_set_and_sparse_formulations_give_the_same_run(scenario, limited):
    # 2 s under the 3 N*m limit: saturated start, then the approach, against
    # the reference solve in the loop. Per step the two agree to ~1e-10 N*m
    # (measured 3e-11); 1e-6 N*m (the project's bound) and 1e-8 in the state
    # (rad, rad/s) leave room for the integrator's error control to amplify
    # it at the exit from saturation.
    sc = dataclasses.replace(scenario, torque_limit=LIMIT, duration=2.0)
    active_set = MpcController(
        design=limited, dt=sc.dt, horizon=N, terminal_cost="dare", solver="clarabel", formulation="active_set"
    )
    active_set.set_name("mpc")
    fast = simulate(scenario=sc, controller=active_set)
    reference = MpcController(
        design=limited,
        dt=sc.dt,
        horizon=N,
        terminal_cost="dare",
        solver="clarabel",
        problem=ReferenceMpcProblem(design=limited, horizon=N),
    )
    reference.set_name("mpc")
    ref = simulate(scenario=sc, controller=reference)
    assert not fast.fallback.any() and not ref.fallback.any()
    assert (np.abs(fast.u) >= LIMIT - 1e-9).sum() >= 40, "the limit was not active for long"
    assert np.abs(fast.u - ref.u).max() <= 1e-6
    assert np.abs(fast.x - ref.x).max() <= 1e-8


def test_active_set_answers_far_from_upright_where_the_sparse_program_fails(limited):
    # q1 = 1 rad, |u| <= 5 N*m: the sparse program's predicted costs reach
    # ~1e15 and Clarabel at default tolerances calls it infeasible
    # (test_mpc.py). The plan saturates over the whole horizon, a working set
    # too long for the equality-constrained solves, so the safeguard answers:
    # a plan, not a fallback. Independent evidence that it is right: it is
    # feasible and costs no more than the clipped-LQR plan, a feasible
    # alternative (both costed as sum v_k^2, the identity's terms).
    design = dataclasses.replace(limited, torque_limit=5.0)
    x0 = np.array([1.0, 0.0, 0.0, 0.0])
    problem = ActiveSetMpcProblem(design=design, horizon=N)
    U = problem.solve(x0)
    assert U is not None, problem.last_status
    assert np.abs(U).max() <= 5.0 * (1 + 1e-9)
    Ad, Bd, K = design.model.Ad, design.model.Bd, design.K

    def sum_v2(inputs):
        x, total = x0.copy(), 0.0
        for u in inputs:
            total += (u + (K @ x)[0]) ** 2
            x = Ad @ x + Bd[:, 0] * u
        return total

    x, clipped = x0.copy(), []
    for _ in range(N):
        clipped.append(design.saturated_lqr(x))
        x = Ad @ x + Bd[:, 0] * clipped[-1]
    assert sum_v2(U) <= sum_v2(clipped) * (1 + 1e-9)


def test_prefix_elimination_gives_drakes_own_solution_and_multipliers(limited, states, reference):
    # A saturated prefix of W is eliminated by forward substitution and its
    # multipliers recovered by back substitution. Independent computation: the
    # same working set given whole to Drake's equality-constrained QP solver,
    # min (R + Bd'SBd)|v|^2 s.t. (f + L v)_W = s u_max. Tolerances: 1e-9 N*m on
    # u and 1e-6 relative on the multipliers (the full solve squares cond(L_W);
    # measured agreement ~1e-10 and ~1e-9).
    from pydrake.solvers import MathematicalProgram

    from acrobot_drake.qp.active_set import _equality_qp_solver

    i = int(np.argmax((np.abs(reference) > LIMIT - 1e-6).sum(axis=1)))
    problem = ActiveSetMpcProblem(design=limited, horizon=N)
    f = problem._F @ states[i]
    saturated = np.flatnonzero(np.abs(reference[i]) > LIMIT - 1e-6)
    assert saturated[0] == 0 and saturated.size >= 10  # a prefix to eliminate
    working = {int(k): float(np.sign(reference[i][k])) for k in saturated}
    u, duals = problem._solve_working_set(f, working)

    steps = np.array(sorted(working))
    m = steps[-1] + 1
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(m)
    prog.AddQuadraticCost(2.0 * problem._weight * np.eye(m), np.zeros(m), v, is_convex=True)
    rhs = np.array([working[k] for k in steps]) * LIMIT - f[steps]
    binding = prog.AddLinearEqualityConstraint(problem._L[steps, :m], rhs, v)
    result = _equality_qp_solver().Solve(prog)
    assert result.is_success()
    u_full = f + problem._L[:, :m] @ result.GetSolution(v)
    full_duals = np.asarray(result.GetDualSolution(binding))
    assert np.abs(u - u_full).max() <= 1e-9
    ours = np.array([duals[k] for k in steps])
    assert np.abs(ours - full_duals).max() <= 1e-6 * np.abs(full_duals).max()
