"""Both MPCs against independent facts: LQR equivalence, constraint handling,
optimality against a feasible alternative, Newton = direct solve."""

import dataclasses
import types

import numpy as np
import pytest

from acrobot_drake.controllers import make_controller
from acrobot_drake.controllers.mpc import MpcConfig
from acrobot_drake.controllers.mpc_paper import PaperMpc, prediction_matrices
from acrobot_drake.qp import MpcProblem, solve_status_ok


def _rollout_cost(design, x0, U, *, terminal):
    """sum_{k<N} x_k^T Q x_k + R u_k^2 + x_N^T terminal x_N on the linear model,
    minus the constant x0^T Q x0 (the QP's objective)."""
    Ad, Bd, Q, R = design.model.Ad, design.model.Bd, design.Q, float(design.R[0, 0])
    x = np.asarray(x0, dtype=float)
    cost = 0.0
    for k, u in enumerate(U):
        if k > 0:
            cost += x @ Q @ x
        cost += R * u * u
        x = Ad @ x + Bd[:, 0] * u
    return cost + x @ terminal @ x


def _clipped_lqr_plan(design, x0, N):
    Ad, Bd = design.model.Ad, design.model.Bd
    x, U = np.asarray(x0, dtype=float), []
    for _ in range(N):
        u = design.saturated_lqr(x)
        U.append(u)
        x = Ad @ x + Bd[:, 0] * u
    return np.array(U)


def test_unconstrained_mpc_with_dare_terminal_cost_is_the_lqr(design):
    # With x_N weighted by S the finite-horizon problem has the infinite-horizon
    # value function as its tail, so its whole plan is the LQR's:
    # u_k = -K (Ad - Bd K)^k x0. Tolerance 1e-6 N*m: Clarabel's default
    # tolerances (1e-8 relative) on inputs of a few N*m, with margin.
    problem = MpcProblem(design=design, horizon=200, terminal_cost="dare", solver="clarabel")
    closed = design.model.Ad - design.model.Bd @ design.K
    rng = np.random.default_rng(11)
    for _ in range(5):
        x0 = rng.normal(size=4) * [0.03, 0.1, 0.03, 0.2]
        U = problem.solve(x0)
        assert U is not None, problem.last_status
        expected, x = [], x0.copy()
        for _k in range(200):
            expected.append(-(design.K @ x)[0])
            x = closed @ x
        err = np.abs(U - expected).max()
        assert err < 1e-6, f"max |u_mpc - u_lqr| over the plan = {err:.3g} N*m at x0 = {x0}"


@pytest.mark.parametrize("solver", ["clarabel", "osqp", "scs"])
def test_each_pinned_solver_gives_the_lqr_input_at_the_papers_x0(design, scenario, solver):
    # The first input only, per solver; OSQP and SCS are first-order methods with
    # default tolerances ~1e-4..1e-5 relative, hence 1e-4 N*m on ~5.5 N*m here.
    problem = MpcProblem(design=design, horizon=200, solver=solver)
    U = problem.solve(scenario.x0_array)
    assert U is not None, problem.last_status
    assert abs(U[0] - (-(design.K @ scenario.x0_array)[0])) < 1e-4


@pytest.mark.slow
def test_torque_limited_mpc_never_exceeds_the_limit_and_beats_clipped_lqr(design, scenario):
    # Closed loop on the discrete linear model from the paper's x0 with a 3 N*m
    # limit (the LQR asks for 5.5 N*m at the start). Facts checked:
    # - no applied input exceeds the limit;
    # - at some steps the MPC's input differs from clipped LQR (by > 0.1 N*m);
    # - at every such step the MPC's plan costs no more than the clipped-LQR
    #   plan from the same state (a feasible point of the same QP), up to the
    #   solver's tolerance.
    limited = dataclasses.replace(design, torque_limit=3.0)
    problem = MpcProblem(design=limited, horizon=200)
    Ad, Bd = design.model.Ad, design.model.Bd
    x = scenario.x0_array.copy()
    differing = 0
    for _ in range(120):
        U = problem.solve(x)
        assert U is not None, problem.last_status
        assert np.abs(U).max() <= 3.0 + 1e-7
        u = float(np.clip(U[0], -3.0, 3.0))
        u_lqr = limited.saturated_lqr(x)
        if abs(u - u_lqr) > 0.1:
            differing += 1
            plan_lqr = _clipped_lqr_plan(limited, x, 200)
            j_mpc = _rollout_cost(design, x, U, terminal=design.S)
            j_lqr = _rollout_cost(design, x, plan_lqr, terminal=design.S)
            assert j_mpc <= j_lqr * (1 + 1e-7), (j_mpc, j_lqr)
        x = Ad @ x + Bd[:, 0] * u
    assert differing >= 5, f"MPC differed from clipped LQR at only {differing} steps"


def test_mpc_controller_falls_back_to_saturated_lqr_when_the_solve_fails(design, scenario):
    # Far from upright (q1 = 1 rad) the linear prediction grows by ~e^12 over the
    # 2 s horizon and Clarabel reports the sparse QP infeasible: the controller
    # must apply clip(-K x) and raise its fallback flag, not crash or use garbage.
    # (The active-set formulation solves this state: test_mpc_formulations.py.)
    sc = dataclasses.replace(scenario, torque_limit=5.0, controller_configs={"mpc": MpcConfig(formulation="sparse")})
    limited = dataclasses.replace(design, torque_limit=5.0)
    controller = make_controller("mpc", design=limited, scenario=sc)
    x = np.array([1.0, 0.0, 0.0, 0.0])
    context = controller.CreateDefaultContext()
    controller.get_input_port().FixValue(context, x)
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context)
    u, _, fallback = (updated.get_vector(i).GetAtIndex(0) for i in range(3))
    assert controller.problem.last_status != "Solved"
    assert fallback == 1.0
    assert u == limited.saturated_lqr(x) == 5.0  # -K x = +245 N*m, clipped


def test_solver_status_rejects_almost_solved_even_when_drake_reports_success():
    # Drake's is_success() is true for Clarabel's AlmostSolved; the controller
    # must not be.
    def fake(status):
        return types.SimpleNamespace(
            is_success=lambda: True,
            get_solver_details=lambda: types.SimpleNamespace(status=status),
            get_solution_result=lambda: "kSolutionFound",
        )

    assert solve_status_ok("clarabel", fake("Solved"))[0]
    assert not solve_status_ok("clarabel", fake("AlmostSolved"))[0]


def test_prediction_matrices_reproduce_a_rollout(design):
    # Y = F x + G U stacks x_1..x_N of x+ = Ad x + Bd u (C = I).
    N = 30
    F, G = prediction_matrices(design.model.Ad, design.model.Bd, N)
    rng = np.random.default_rng(5)
    x0, U = rng.normal(size=4), rng.normal(size=N)
    x, Y = x0.copy(), []
    for u in U:
        x = design.model.Ad @ x + design.model.Bd[:, 0] * u
        Y.append(x)
    np.testing.assert_allclose(F @ x0 + G @ U, np.concatenate(Y), rtol=1e-10, atol=1e-12)


@pytest.mark.slow
def test_paper_newton_iteration_equals_a_direct_solve_of_the_same_qp(design):
    # The same QP solved by QR least squares: min ||Qbar^1/2 (F x + G U)||^2 +
    # W ||U||^2, whose matrix has cond ~ sqrt(cond H), so it is the accurate
    # reference. Newton works on H itself (normal equations): its error is
    # bounded by ~cond(H) eps ||U||; the test allows 10x that bound.
    W, N = 0.01, 200
    mpc = PaperMpc(design=design, horizon=N, W=W, newton_tolerance=1e-8, newton_max_iterations=10)
    Qh = np.kron(np.eye(N), np.diag(np.sqrt(np.diag(design.Q))))
    A_ls = np.vstack([Qh @ mpc.G, np.sqrt(W) * np.eye(N)])
    bound_rel = 10 * np.linalg.cond(mpc.H) * np.finfo(float).eps
    rng = np.random.default_rng(2)
    for _ in range(4):
        x = rng.normal(size=4) * [0.02, 0.1, 0.02, 0.1]
        U_newton = mpc.solve(x, rng.normal(size=N))  # from an arbitrary start
        b_ls = np.concatenate([-Qh @ mpc.F @ x, np.zeros(N)])
        U_direct = np.linalg.lstsq(A_ls, b_ls, rcond=None)[0]
        err = np.abs(U_newton - U_direct).max()
        assert err <= bound_rel * np.abs(U_direct).max(), (err, bound_rel * np.abs(U_direct).max())
        # The quadratic is minimised in one Newton step; the tolerance then stops it.
        assert mpc.last_iterations == 1


def test_paper_mpc_equals_the_sparse_mathematical_program_with_no_terminal_cost(design):
    # The paper's cost sum_{i=1..n} x_i^T Q x_i + W sum u^2 is exactly the sparse
    # MPC's with terminal_cost="none" and R = W: two formulations and two
    # solvers (Newton on the condensed H, Clarabel on (x, u)) of one QP. Same
    # error bound as above (the condensed side dominates it).
    W, N = 0.01, 200
    mpc = PaperMpc(design=design, horizon=N, W=W, newton_tolerance=1e-8, newton_max_iterations=10)
    sparse = MpcProblem(design=dataclasses.replace(design, R=np.array([[W]])), horizon=N, terminal_cost="none")
    bound_rel = 10 * np.linalg.cond(mpc.H) * np.finfo(float).eps
    rng = np.random.default_rng(4)
    for _ in range(3):
        x = rng.normal(size=4) * [0.02, 0.1, 0.02, 0.1]
        U_sparse = sparse.solve(x)
        assert U_sparse is not None, sparse.last_status
        err = np.abs(mpc.solve(x, np.zeros(N)) - U_sparse).max()
        assert err <= bound_rel * np.abs(U_sparse).max(), (err, bound_rel * np.abs(U_sparse).max())


def test_paper_mpc_with_W_equal_R_is_unstable_and_W_0_01_is_stable(design):
    # The reproduction's central fact (docs/reproduction.md): on the Spong parameters the
    # paper's MPC with W = R = 1 has closed-loop spectral radius > 1.
    def rho(W):
        gain = PaperMpc(design=design, horizon=200, W=W, newton_tolerance=1e-8, newton_max_iterations=10).linear_gain()
        # independent of Design.spectral_radius on purpose
        return np.abs(np.linalg.eigvals(design.model.Ad - design.model.Bd @ gain)).max()

    assert rho(1.0) > 1.0
    assert rho(0.01) < 1.0


def test_paper_mpc_rejects_a_horizon_whose_hessian_is_singular(design):
    with pytest.raises(ValueError, match="horizon 400"):
        PaperMpc(design=design, horizon=400, W=0.01, newton_tolerance=1e-8, newton_max_iterations=10)
