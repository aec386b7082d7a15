"""The exact MPC (acrobot_drake.qp.exact) against the MathematicalProgram's own reference solve, on every state
set of acrobot_drake.bench.state_sets: the same optimum to 1e-6 N*m, no fallbacks, warm equal to cold, the limit
never exceeded, and a KKT certificate that rejects wrong working sets. No timing here."""

import dataclasses

import numpy as np
import pytest
from exact_qp import make_qp, sum_v2

from acrobot_drake.bench.state_sets import (
    box_states,
    closed_loop_states,
    fallen_states,
    pushed_sequence,
    spinning_states,
)
from acrobot_drake.qp import MpcProblem, ReferenceMpcProblem
from acrobot_drake.qp.exact import ExactMpcQp, qp_arrays_from_program

N = 200
#: The project's exactness bound on |u - u_ref|, N*m.
TOLERANCE = 1e-6


def test_solver_data_is_the_programs(design):
    # The MathematicalProgram is the single source of truth: the arrays read from its bindings are the design's
    # (exactly: the program holds 2 W and we halve it), and K, recomputed from the terminal weight, equals the
    # DLQR gain to 1e-9 relative (two ways of solving the same 1x1 system).
    limited = dataclasses.replace(design, torque_limit=3.0)
    data = qp_arrays_from_program(MpcProblem(design=limited, horizon=30))
    assert data["horizon"] == 30 and data["torque_limit"] == 3.0
    for name, ours in (("Ad", design.model.Ad), ("Bd", design.model.Bd), ("Q", design.Q), ("R", design.R)):
        assert np.array_equal(data[name], ours), name
    assert np.abs(data["S"] - design.S).max() <= 1e-15 * np.abs(design.S).max() * 10
    assert np.abs(data["K"] - design.K).max() <= 1e-9 * np.abs(design.K).max()
    # Same plans from both: 1e-9 N*m, the effect of K's rounding-level difference (measured 1.4e-12).
    qp = ExactMpcQp(**data)
    x0 = np.array([0.02, 0.0, 0.001, 0.01])
    assert np.abs(qp.solve(x0)[0] - make_qp(design, 3.0, 30).solve(x0)[0]).max() <= 1e-9


def _sets(rng):
    return {
        "box x1": (3.0, box_states(rng, 8, 1)),
        "box x3": (3.0, box_states(rng, 8, 3)),
        "box x10": (3.0, box_states(rng, 6, 10)),
        "box x20": (3.0, box_states(rng, 6, 20)),
        "fallen": (3.0, fallen_states(rng, 5)),
        "spinning": (3.0, spinning_states(rng, 5)),
        "box x3 at 1 N*m": (1.0, box_states(rng, 5, 3)),
        "box x3 at 10 N*m": (10.0, box_states(rng, 5, 3)),
    }


@pytest.mark.parametrize("name", list(_sets(np.random.default_rng(0))))
def test_exact_optimum_on_each_state_set(design, name):
    # Cold solves against the reference (Clarabel at 1e-12 on the sparse program, polished by SciPy's sparse LU
    # and KKT-checked). Where the reference certified its plan, the whole plans agree to 1e-6 N*m (both are KKT
    # points of one strictly convex QP; measured ~1e-11 near upright). Where it did not (Clarabel fails on many
    # far states), ours must still be certified and cost no more than the reference's plan if that is feasible.
    limit, states = _sets(np.random.default_rng(0))[name]
    qp = make_qp(design, limit)
    reference = ReferenceMpcProblem(design=dataclasses.replace(design, torque_limit=limit), horizon=N)
    compared = 0
    for x in states:
        U, working, info = qp.solve(x)
        assert not info.fallback, info.status
        assert np.abs(U).max() <= limit * (1 + 1e-12)
        U_ref = reference.solve(x)
        if U_ref is not None and reference.last_polished:
            compared += 1
            assert np.abs(U - U_ref).max() <= TOLERANCE, (name, x)
        elif U_ref is not None and np.abs(U_ref).max() <= limit * (1 + 1e-9):
            # 1e-9 relative: the two costs are ~1e2..1e15 and rounding is relative.
            assert sum_v2(design, x, U) <= sum_v2(design, x, U_ref) * (1 + 1e-9)
    if name.startswith("box x1") or name.startswith("box x3"):
        assert compared == len(states), "the reference should certify every state near upright"


@pytest.mark.parametrize("horizon", [25, 800])
def test_exact_at_short_and_long_horizons(design, horizon):
    # The horizons the MPC is held to (25 to 800), on box x1 states (3 N*m), 1e-6 N*m as above where
    # the reference certified.
    # (At N = 800 the reference fails on some of them, and on box x3 states so does this solver at times: see
    # the module docstring of acrobot_drake.qp.exact.)
    rng = np.random.default_rng(4)
    qp = make_qp(design, 3.0, horizon)
    reference = ReferenceMpcProblem(design=dataclasses.replace(design, torque_limit=3.0), horizon=horizon)
    compared = saturated = 0
    for x in box_states(rng, 6, 1):
        U, _, info = qp.solve(x)
        assert not info.fallback, info.status
        U_ref = reference.solve(x)
        if U_ref is not None and reference.last_polished:
            compared += 1
            assert np.abs(U - U_ref).max() <= TOLERANCE
            saturated += int(np.any(np.abs(U) >= 3.0 - 1e-9))
    assert compared >= 4 and saturated >= 2


def test_zero_fallbacks_on_the_hard_sets(design):
    # Every state set beyond the closed loop, at limits 1, 3 and 10 N*m: a certified plan each time (the
    # certificate is the full QP's KKT conditions, recomputed here by the public kkt()), within the limit.
    rng = np.random.default_rng(11)
    states = np.vstack([box_states(rng, 15, 20), fallen_states(rng, 15), spinning_states(rng, 15)])
    for limit in (1.0, 3.0, 10.0):
        qp = make_qp(design, limit)
        for x in states:
            U, working, info = qp.solve(x)
            assert not info.fallback, (limit, x, info.status)
            assert qp.certified(qp.kkt(x, U, working))
            assert np.abs(U).max() <= limit * (1 + 1e-12)


@pytest.fixture(scope="module")
def closed_loop():
    # 1.5 s of the closed loop at 3 N*m (saturated start, then the approach), and the same with 6 pushes.
    states = closed_loop_states(3.0, 1.5)
    pushed, _ = pushed_sequence(states, np.random.default_rng(2), pushes=6)
    return states, pushed


def test_warm_equals_cold_along_closed_loops(design, closed_loop):
    # One strictly convex QP per state: the warm start changes the path, not the optimum. 1e-9 N*m: both plans
    # are Riccati solutions of the same working set up to steps sitting exactly at the limit (rounding only).
    qp = make_qp(design, 3.0)
    for states in closed_loop:
        working = None
        iterations_warm = iterations_cold = 0
        for x in states:
            U_warm, working, info_warm = qp.solve(x, working)
            U_cold, _, info_cold = qp.solve(x)
            assert not info_warm.fallback and not info_cold.fallback
            assert np.abs(U_warm - U_cold).max() <= 1e-9
            iterations_warm += info_warm.iterations
            iterations_cold += info_cold.iterations
        assert iterations_warm <= iterations_cold


def test_closed_loop_plans_match_the_reference(design, closed_loop):
    # Every 5th state of the (pushed) closed loop: warm-started plans against the reference, 1e-6 N*m.
    qp = make_qp(design, 3.0)
    reference = ReferenceMpcProblem(design=dataclasses.replace(design, torque_limit=3.0), horizon=N)
    _, pushed = closed_loop
    working = None
    for i, x in enumerate(pushed):
        U, working, info = qp.solve(x, working)
        assert not info.fallback
        if i % 5 == 0:
            U_ref = reference.solve(x)
            if U_ref is not None and reference.last_polished:
                assert np.abs(U - U_ref).max() <= TOLERANCE


def _long_saturated_state(qp):
    """A box x3 state whose optimal plan holds >= 20 steps and leaves >= 5 free."""
    for x in box_states(np.random.default_rng(7), 20, 3):
        U, working, _ = qp.solve(x)
        if np.sum(working != 0) >= 20 and np.sum(working == 0) >= 5:
            return x, U, working
    pytest.fail("no state with a long saturated plan")


def test_certificate_rejects_wrong_working_sets(design):
    # A state whose optimal plan holds a long run (box x3, 3 N*m). The recursion's plan for the optimal W passes
    # the KKT check; with one held step released, one free step held, or the held steps' signs flipped, the
    # recursion's plan is the exact optimum of a wrong restricted QP, and the check must reject it. So must it
    # reject the optimal plan with one free input moved by 1e-5 N*m (stationarity).
    qp = make_qp(design, 3.0)
    x, U, working = _long_saturated_state(qp)
    assert qp.certified(qp.kkt(x, qp.plan_for(x, working), working))
    held, free = np.flatnonzero(working != 0), np.flatnonzero(working == 0)
    wrong = []
    released = working.copy()
    released[held[len(held) // 2]] = 0
    wrong.append(released)
    extra = working.copy()
    extra[free[0]] = 1
    wrong.append(extra)
    flipped = working.copy()
    flipped[held] = -flipped[held]
    wrong.append(flipped)
    for W in wrong:
        assert not qp.certified(qp.kkt(x, qp.plan_for(x, W), W))
    nudged = U.copy()
    nudged[free[0]] += 1e-5
    assert not qp.certified(qp.kkt(x, nudged, working))


def test_without_a_limit_the_plan_is_the_lqr_plan(design):
    # torque_limit = inf: no constraint, v = 0, u_k = -K (Ad - Bd K)^k x0 (1e-12 N*m: rounding only).
    qp = make_qp(design, np.inf)
    x0 = np.array([0.3, -1.0, 0.2, 3.0])
    closed = design.model.Ad - design.model.Bd @ design.K
    x, expected = x0.copy(), []
    for _ in range(N):
        expected.append(-(design.K @ x)[0])
        x = closed @ x
    U, working, info = qp.solve(x0)
    assert info.method == "lqr" and not working.any()
    assert np.abs(U - expected).max() <= 1e-12 * max(1.0, np.abs(expected).max())


def test_a_solver_failure_returns_a_flag_never_an_unchecked_plan(design, monkeypatch):
    # With the active-set loops capped at one iteration each, the switch search and DAQP "failing", a hard state
    # cannot be solved:
    # the answer is U = None and info.fallback, not a plan. With DAQP allowed, DAQP's working set, polished and
    # certified, gives the reference's plan.
    x, _, _ = _long_saturated_state(make_qp(design, 3.0))
    qp = make_qp(design, 3.0, max_pdas_iterations=1, max_run_iterations=1)
    monkeypatch.setattr(qp, "_daqp_working_set", lambda x0, f: None)
    monkeypatch.setattr(qp, "_switch_search", lambda x0, first, tail: (None, 1, None))
    U, working, info = qp.solve(x)
    assert U is None and info.fallback and not working.any()
    monkeypatch.undo()
    U, working, info = qp.solve(x)
    assert not info.fallback and info.method == "daqp"
    assert qp.certified(qp.kkt(x, U, working))


def test_refined_certificate_on_a_stiff_plan(design):
    # N = 800, a box x3 state at 3 N*m whose optimal plan holds 11 steps, frees one, and holds the 788 others:
    # the cost's curvature in the free step is ~7e41, so the plain relative stationarity test fails on rounding
    # alone (measured 8e-5) and the Newton refinement certifies it (step ~4e-15 N*m). Independent evidence that
    # the free input is optimal: by a plain rollout, moving it by +-1e-9 N*m raises the cost (by ~4e23, against
    # a cost of ~6e15). (Moving a held input alone is no such test here: the raw gradient there is dominated by
    # the free input's rounding times the huge cross-curvature, which is what the refinement removes.)
    from acrobot_drake.qp.exact import _kkt

    horizon = 800
    qp = make_qp(design, 3.0, horizon)
    x = box_states(np.random.default_rng(4), 3, 3)[1]
    U, working, info = qp.solve(x)
    assert not info.fallback and 0 < info.step <= 1e-12
    grad, scale = np.empty(horizon), np.empty(horizon)
    _, plain_stationarity, _ = _kkt(qp.A, qp.B, qp.K, qp.weight, x, U, working, 3.0, grad, scale)
    assert plain_stationarity > qp.tol_s
    free = np.flatnonzero(working == 0)
    held = np.flatnonzero(working != 0)
    assert free.size == 1 and held.size == horizon - 1
    base = sum_v2(design, x, U)
    for move in (1e-9, -1e-9):
        V = U.copy()
        V[free[0]] += move
        assert sum_v2(design, x, V) > base, move
