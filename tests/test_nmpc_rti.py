"""The RTI NMPC: its QP against Drake's own solver, convergence to the SNOPT reference, the LQR
limit near upright, the torque limit, resets, determinism."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.solvers import ClarabelSolver
from scipy.linalg import solve_discrete_are

from acrobot_drake.linearization import discretize, linearize_upright
from acrobot_drake.nmpc import rti
from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.nmpc.rti import ConvergedReference, RtiMemory, RtiNmpc

Q = np.diag([10.0, 1.0, 10.0, 1.0])  # the project's weights per dt = 0.01 s
R = 1.0
LIMIT = 3.0  # N*m


@pytest.fixture(scope="module")
def model():
    return AcrobotModel.from_plant()


@pytest.fixture(scope="module")
def nmpc(model):
    return RtiNmpc(model=model, Q=Q, R=R, torque_limit=LIMIT)


def _closed_loop(nmpc, model, x0, steps):
    """The RTI on the RK4 model (10 substeps per dt); returns the states, inputs and infos."""
    x, memory = np.array(x0, dtype=float), None
    states, inputs, infos = [], [], []
    for _ in range(steps):
        u, memory, info = nmpc.step(x, memory)
        states.append(x.copy())
        inputs.append(u)
        infos.append(info)
        for _ in range(10):
            x = model.rk4_step(x, u, nmpc.dt / 10)
    return np.array(states), np.array(inputs), infos


def test_qp_answer_equals_drakes_clarabel_on_the_same_program(nmpc, model):
    # The step solves the Drake program with DAQP on the data read back from it; Clarabel (through
    # Drake's Solve) on that same program must find the same plan. States: the first iterations
    # from x0 = [0.03, 0, 0, 0] (limit active on most of the horizon) and a few closed-loop ones.
    # Clarabel is an interior-point method at its default 1e-8 tolerances: 1e-5 N*m.
    x = np.array([0.03, 0.0, 0.0, 0.0])
    memory = nmpc.lqr_rollout(x)
    checked = 0
    for _ in range(3):
        plan, info = nmpc.iterate(x, memory)
        result = ClarabelSolver().Solve(nmpc.prog)
        assert result.is_success()
        rows = nmpc.limit_rows.evaluator()
        f = LIMIT - rows.upper_bound()  # the rows are -u_max - f <= L v <= u_max - f
        u_clarabel = f + rows.GetDenseA() @ result.GetSolution(nmpc.v)
        assert np.abs(u_clarabel - plan.U).max() <= 1e-5
        assert info["n_active"] > 0
        # DAQP's answer carries the KKT certificate to 1e-9 relative.
        assert info["kkt"]["primal"] <= 1e-9 * LIMIT and info["kkt"]["stationarity"] <= 1e-9
        memory = plan
        checked += 1
    assert checked == 3


@pytest.mark.parametrize(
    "x0, min_active",
    [([0.03, 0.0, 0.0, 0.0], 40), ([0.015, 0.0, 0.0, 0.0], 1)],
    ids=["saturated-horizon", "one-active-step"],
)
def test_rti_iterated_to_convergence_equals_the_converged_reference(nmpc, x0, min_active):
    # A Gauss-Newton SQP fixed point is a KKT point of the NLP. From x0 = [0.03, 0, 0, 0] (the
    # limit active on 47 of 50 intervals) the full-step iteration converges linearly (measured
    # rate ~0.05 per iteration) to a rounding floor of ~1e-11 N*m in 11 iterations; from
    # [0.015, 0, 0, 0] the limit binds on one interval only.
    x0 = np.array(x0)
    memory = nmpc.lqr_rollout(x0)
    for _ in range(20):
        new, _ = nmpc.iterate(x0, memory)
        change = np.abs(new.U - memory.U).max()
        memory = new
    assert change < 1e-9
    assert np.count_nonzero(memory.lam) >= min_active  # the limit really is active: a constrained NLP
    # IPOPT (tol 1e-12, capped at 200 iterations and 30 s) from its own clipped-LQR guess:
    # an interior point stays ~1e-7 N*m inside the active bounds (measured 1.1e-7), so 1e-6.
    ipopt = ConvergedReference(nmpc, solver="ipopt", max_iterations=200, time_limit=30.0)
    plan, result = ipopt.solve(x0)
    assert result.is_success()
    assert np.abs(plan.U - memory.U).max() <= 1e-6
    assert np.abs(plan.X - memory.X).max() <= 1e-6
    # Costs agree to first order in that offset times the multipliers (~1e2): 1e-7 relative
    # (measured 2e-8).
    assert abs(ipopt.cost(plan) - ipopt.cost(memory)) <= 1e-7 * ipopt.cost(plan)
    # SNOPT (major optimality and feasibility 1e-10) started at the RTI's fixed point certifies
    # it optimal (its exit "optimality conditions satisfied", info 1) and does not move it.
    # (From the clipped-LQR guess SNOPT stops 9e-5 N*m away with info 41, "current point cannot
    # be improved": that is why IPOPT is the reference above.)
    snopt = ConvergedReference(nmpc, solver="snopt", max_iterations=300, time_limit=30.0)
    plan, result = snopt.solve(x0, memory)
    assert result.is_success() and result.get_solver_details().info == 1
    assert np.abs(plan.U - memory.U).max() <= 1e-9


def test_sqp_iterations_per_step_converge_to_the_nlps_first_input(model, nmpc):
    # A step with k SQP iterations from a cold start is k Gauss-Newton iterations from the
    # clipped-LQR rollout. From [0, 0, 0.03, 0] the converged plan's first input is just inside
    # the limit (2.9799 N*m; from the saturated states above u_0 is the limit for one iteration
    # and for many alike), the iteration converges linearly, so 12 iterations reach the fixed
    # point's first input to 1e-9 N*m, while one iteration (the RTI) is measurably away from it
    # (measured 1.04e-3 N*m; > 1e-4, else this test would not tell the option works).
    x0 = np.array([0.0, 0.0, 0.03, 0.0])
    memory = nmpc.lqr_rollout(x0)
    for _ in range(20):
        memory, _ = nmpc.iterate(x0, memory)
    u_fixed = memory.U[0]
    many = RtiNmpc(model=model, Q=Q, R=R, torque_limit=LIMIT, sqp_iterations=12)
    u_many, _, info = many.step(x0, None)
    assert info["sqp_iterations"] == 12 and not info["reset"]
    assert abs(u_many - u_fixed) <= 1e-9
    u_one, _, info_one = nmpc.step(x0, None)
    assert info_one["sqp_iterations"] == 1
    assert abs(u_one - u_fixed) > 1e-4
    with pytest.raises(ValueError, match="sqp_iterations"):
        RtiNmpc(model=model, Q=Q, R=R, torque_limit=LIMIT, sqp_iterations=0)


def _rk4_discretisation(A, B, h):
    """The RK4 one-step map of xdot = A x + B u with u held: Taylor of e^{Ah} to 4th order."""
    Ah = A * h
    I = np.eye(A.shape[0])
    Ad = I + Ah @ (I + Ah / 2 @ (I + Ah / 3 @ (I + Ah / 4)))
    Bd = h * (I + Ah / 2 @ (I + Ah / 3 @ (I + Ah / 4))) @ B
    return Ad, Bd


def test_first_input_tends_to_the_lqr_gain_near_upright(nmpc):
    # Near upright with the limit inactive the first input is linear in x: u0 = -K0 x with
    # K0 = (R + Bdt^T P Bdt)^-1 Bdt^T P Adt, P the DARE of the h intervals (weights 2Q, 2R) -
    # computed here from Drake's Linearize, RK4-discretised, and SciPy's DARE, independently of
    # the NMPC's model. The error relative to |K0 x| falls with |x| (nonlinearity ~ |x|),
    # reaching rounding (1e-9) at |x| = 1e-6.
    A, B = linearize_upright()
    Ah, Bh = _rk4_discretisation(A, B, 0.02)
    Adt, Bdt = _rk4_discretisation(A, B, 0.01)
    P = solve_discrete_are(Ah, Bh, 2 * Q, 2 * R * np.eye(1))
    K0 = np.linalg.solve(R + Bdt.T @ P @ Bdt, Bdt.T @ P @ Adt)[0]
    rng = np.random.default_rng(7)
    direction = rng.normal(size=4)
    direction /= np.linalg.norm(direction)
    errors = []
    for scale in (1e-2, 1e-3, 1e-4, 1e-6):
        x = scale * direction
        u, _, info = nmpc.step(x, None)
        assert info["n_active"] == 0 and abs(u) < LIMIT
        errors.append(abs(u + K0 @ x) / abs(K0 @ x))
    assert errors[0] > errors[1] > errors[2] > errors[3]
    assert errors[1] < 1e-4 and errors[3] < 1e-9
    # Against the project's LQR (the dt = 0.01 s ZOH model, weights Q, R): close, not equal.
    # K0 uses P ~= S_dt only up to the h discretisation; measured 0.27% apart.
    Ad, Bd = discretize(A, B, 0.01)
    S = solve_discrete_are(Ad, Bd, Q, R * np.eye(1))
    K_dt = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)[0]
    gap = np.abs(K0 - K_dt).max() / np.abs(K_dt).max()
    assert 1e-3 < gap < 1e-2


def test_the_limit_is_never_exceeded(nmpc, model):
    # Closed loop from a state the NMPC balances, one at its edge (0.03 rad: it falls), and one far
    # off: every applied |u| <= limit, and every certified plan within the limit to 1e-9 relative.
    for x0 in ([0.02, 0.0, 0.0, 0.0], [0.03, 0.0, 0.0, 0.0], [0.3, -1.0, 0.2, 2.0]):
        _, inputs, infos = _closed_loop(nmpc, model, x0, steps=150)
        assert np.all(np.abs(inputs) <= LIMIT)
        for info in infos:
            if "kkt" in info:
                assert info["kkt"]["primal"] <= 1e-9 * LIMIT


def test_it_balances_inside_its_region_where_clipped_lqr_falls(nmpc, model):
    # Along +q1 at 3 N*m, clipped LQR (dt = 0.01 s, Q, R) balances up to 0.0227 rad, the RTI up to
    # 0.0297 (bisection, measured with acrobot_drake.nmpc.measure). At 0.026 rad: LQR falls, RTI
    # balances (|x(5 s)| < 1e-3) with no reset.
    x0 = [0.026, 0.0, 0.0, 0.0]
    states, _, infos = _closed_loop(nmpc, model, x0, steps=500)
    assert np.linalg.norm(states[-1]) < 1e-3
    assert not any(info["reset"] for info in infos)
    A, B = linearize_upright()
    Ad, Bd = discretize(A, B, 0.01)
    S = solve_discrete_are(Ad, Bd, Q, R * np.eye(1))
    K = np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)[0]
    x = np.array(x0)
    for _ in range(500):
        u = np.clip(-K @ x, -LIMIT, LIMIT)
        for _ in range(10):
            x = model.rk4_step(x, u, 0.001)
    assert np.abs(x[0]) > 1.0  # fallen


def test_non_finite_memory_resets_to_a_clipped_lqr_rollout(nmpc):
    # A plan with a NaN, or one so large that its linearisation would overflow, must never reach
    # Drake's UpdateCoefficients (it aborts the process on non-finite data): the step resets (or
    # repairs the plan), says so, and still returns a finite input within the limit.
    x = np.array([0.01, 0.0, 0.0, 0.0])
    good = nmpc.lqr_rollout(x)
    bad_nan = RtiMemory(X=good.X.copy(), U=good.U.copy(), lam=good.lam.copy())
    bad_nan.X[10, 1] = np.nan
    bad_huge = RtiMemory(X=good.X * 1e200, U=good.U, lam=good.lam)
    for memory in (bad_nan, bad_huge):
        with np.errstate(all="ignore"):
            u, new_memory, info = nmpc.step(x, memory)
        if memory is bad_nan:
            assert info["reset"] and info["reset_reason"]
        else:
            # Finite but absurd states are the extreme of a drifted plan: the repair re-simulates
            # the whole plan from x (node 0's defect is ~1e198) before anything overflows.
            assert not info["reset"] and info["repaired"] == nmpc.N
        assert np.isfinite(u) and abs(u) <= LIMIT
        assert np.all(np.isfinite(new_memory.to_vector()))
        # After the reset the retry from the clipped-LQR rollout is an ordinary certified step.
        assert not info["fallback"] and info["kkt"]["primal"] <= 1e-9 * LIMIT
        assert np.all(np.isfinite(nmpc.limit_rows.evaluator().GetDenseA()))


def test_same_inputs_same_outputs_bit_for_bit(model):
    # Two instances, the memory passed through its flat vector form (as the lead keeps it in a
    # Drake Context): identical inputs and memories.
    runs = []
    for _ in range(2):
        nmpc = RtiNmpc(model=model, Q=Q, R=R, torque_limit=LIMIT)
        x, memory, us = np.array([0.025, 0.0, -0.01, 0.05]), None, []
        for _ in range(40):
            u, memory, _ = nmpc.step(x, memory)
            memory = RtiMemory.from_vector(memory.to_vector(), nmpc.N)
            us.append(u)
            x = model.rk4_step(x, u, nmpc.dt)
        runs.append((np.array(us), memory.to_vector()))
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])


def test_compiled_and_python_recursions_agree(nmpc):
    # numba compiles scalar-loop forms of the two recursions; the numpy forms are the fallback.
    # Same arithmetic in another order: rounding only, 1e-12 relative.
    if not rti.COMPILED:
        pytest.skip("numba not installed: only the Python recursions exist")
    rng = np.random.default_rng(3)
    N = nmpc.N
    ABt = np.zeros((N, 5, 6))
    ABt[:, :4, :4] = np.eye(4) + 0.02 * rng.normal(size=(N, 4, 4))
    ABt[:, :4, 4] = rng.normal(size=(N, 4))
    ABt[:, 4, 4] = 1.0
    ABt[:, :4, 5] = 0.02 * rng.normal(size=(N, 4))
    ABtT = np.ascontiguousarray(np.swapaxes(ABt, 1, 2))
    a = rti._riccati(ABt, ABtT, nmpc._QR, nmpc._Pt_N)
    b = rti._riccati_py(ABt, ABtT, nmpc._QR, nmpc._Pt_N)
    assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()
    Acl = np.ascontiguousarray(ABt[:, :, :5]) * 0.99
    Bt = np.ascontiguousarray(ABt[:, :, 5])
    x0t = np.append(rng.normal(size=4), 1.0)
    za, zb = rti._forward(Acl, Bt, x0t), rti._forward_py(Acl, Bt, x0t)
    assert np.abs(za - zb).max() <= 1e-12 * np.abs(zb).max()


def test_the_certificate_rejects_a_wrong_qp_answer(nmpc):
    # The KKT check is what makes the QP answer exact: it must refuse an answer 1e-6 off in v, a
    # multiplier of the wrong sign, and a dropped active constraint (each far above its 1e-9).
    x = np.array([0.03, 0.0, 0.0, 0.0])
    memory = nmpc.lqr_rollout(x)
    nmpc.iterate(x, memory)  # fills the program with this state's QP
    rows, cost = nmpc.limit_rows.evaluator(), nmpc.cost.evaluator()
    L, f, W = rows.GetDenseA(), LIMIT - rows.upper_bound(), 0.5 * np.diag(cost.Q())
    v, lam, _ = nmpc._solve_program(memory.lam)
    nmpc._certificate(W, L, f + L @ v, v, lam)  # the real answer passes
    k = int(np.flatnonzero(lam)[0])
    wrong_sign = lam.copy()
    wrong_sign[k] = -wrong_sign[k]
    dropped = lam.copy()
    dropped[k] = 0.0
    v_off = v + 1e-6
    for v_try, lam_try in ((v_off, lam), (v, wrong_sign), (v, dropped)):
        with pytest.raises(rti.RtiFailure):
            nmpc._certificate(W, L, f + L @ v_try, v_try, lam_try)
