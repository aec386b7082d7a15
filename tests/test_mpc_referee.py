"""The high-precision referee (acrobot_drake.qp.referee) against the reference solve on a small case, and the exact
MPC (acrobot_drake.qp.exact) against the referee on N = 800 states where the double-precision certificate alone
accepted a wrong plan. No timing here."""

import dataclasses

import numpy as np
import pytest
from exact_qp import make_qp

from acrobot_drake.bench.state_sets import box_states
from acrobot_drake.qp import MpcProblem, ReferenceMpcProblem
from acrobot_drake.qp.referee import Referee


def test_referee_agrees_with_the_reference_on_a_small_case(design):
    # N = 25, 3 N*m, box x3 states (mixed plans: free and held steps). The reference (Clarabel + sparse-LU polish,
    # KKT-checked in double) and the referee (100 digits, its own recursion on the original cost, its own
    # adjoint) must both certify the reference's working set, and agree on u_0 to 1e-9 N*m (the reference's
    # polish is exact to rounding at this horizon). The referee's precision check: u_0 and the cost agree on
    # >= 50 digits between 100 and 200 digits. A wrong working set (the optimum's first free step held) must
    # fail the referee's KKT test.
    horizon, limit = 25, 3.0
    limited = dataclasses.replace(design, torque_limit=limit)
    reference = ReferenceMpcProblem(design=limited, horizon=horizon)
    referee = Referee.from_program(MpcProblem(design=limited, horizon=horizon))
    mixed = 0
    for x in box_states(np.random.default_rng(1), 6, 3):
        U_ref = reference.solve(x)
        assert U_ref is not None and reference.last_polished
        working = np.where(np.abs(U_ref) >= limit - 1e-9, np.sign(U_ref), 0).astype(np.int8)
        verdict = referee.check(x, working)
        assert verdict.certified and verdict.agreement >= 50
        assert abs(verdict.U[0] - U_ref[0]) <= 1e-9
        free = np.flatnonzero(working == 0)
        if free.size and np.any(working != 0):
            mixed += 1
            wrong = working.copy()
            wrong[free[0]] = 1 if verdict.U[free[0]] < 0 else -1  # held at the bound it is furthest from
            assert not referee.check(x, wrong, cross_check=False).certified
    assert mixed >= 3


#: N = 800, 3 N*m box states where the earlier solver returned a wrong plan, certified in double: a spurious run of
#: 15 steps at the opposite bound near step 250 (found by warm/cold cross-checks along sequences of unrelated
#: states, seeds 2 and 31; the referee finds that plan's multiplier at the run's first step of the wrong sign,
#: -3.9e13 / -3.5e13, and its cost 2.9% / 2.3% above the optimum's).
STATES_800 = [
    [0.01732663186469761, -0.07243858140781047, 0.002054565353138751, -0.1276994740414435],
    [0.005322833308164405, -0.06905129173430781, -0.013463672584495311, -0.0485204791150678],
]


@pytest.mark.parametrize("x", STATES_800)
def test_exact_returns_the_referees_optimum_at_n800(design, x):
    # Cold and warm (from a wrong warm start: the plan with the spurious run), the solver's working set must be
    # the one the referee certifies (100 digits, exact KKT: no wrong-signed multiplier at all), and u_0 equal to
    # the referee's to 1e-9 N*m; and the referee must reject the spurious plan (so the test could fail).
    horizon, limit = 800, 3.0
    x = np.array(x)
    qp = make_qp(design, limit, horizon)
    referee = Referee.from_program(MpcProblem(design=dataclasses.replace(design, torque_limit=limit), horizon=horizon))
    U, working, info = qp.solve(x)
    verdict = referee.check(x, working, cross_check=False)
    assert not info.fallback and verdict.certified
    assert abs(U[0] - verdict.U[0]) <= 1e-9
    spurious = working.copy()
    first_switch = int(np.flatnonzero(working == 0)[0])
    sign = int(working[first_switch + 1])
    spurious[246:261] = -sign
    bad = referee.check(x, spurious, cross_check=False)
    assert not bad.certified and bad.cost > verdict.cost
    shifted = np.concatenate([[working[0]], spurious[:-1]])  # so that the solver's shift by one gives `spurious`
    U_warm, working_warm, _ = qp.solve(x, shifted)
    assert np.array_equal(working_warm, working) and abs(U_warm[0] - U[0]) <= 1e-9


def test_exact_is_the_referees_optimum_where_the_reference_differs_at_2p5(design):
    # The 2.5 N*m closed loop's state at t = 4.8 s (bench.state_sets.closed_loop_states(2.5), index 480; printed by
    # analysis/exact_referee.py loop25), where the reference's polished u_0 and this solver's differ by 2.5e-6
    # N*m, over the project's 1e-6. Both have the same working set; the referee certifies it and its u_0 is this
    # solver's to 1e-9 N*m (measured 9.8e-14), while the reference is farther than 1e-6 (measured 2.5e-6).
    horizon, limit = 200, 2.5
    x = np.array([2.0496823530562143, 1.2178083430581756, 2.5244044836866557, -3.8333540068304774])
    limited = dataclasses.replace(design, torque_limit=limit)
    qp = make_qp(design, limit, horizon)
    U, working, info = qp.solve(x)
    verdict = Referee.from_program(MpcProblem(design=limited, horizon=horizon)).check(x, working)
    assert not info.fallback and verdict.certified and verdict.agreement >= 50
    assert abs(U[0] - verdict.U[0]) <= 1e-9
    reference = ReferenceMpcProblem(design=limited, horizon=horizon)
    U_ref = reference.solve(x)
    assert U_ref is not None and reference.last_polished
    assert np.array_equal(np.where(np.abs(U_ref) >= limit - 1e-9, np.sign(U_ref), 0), working)
    assert abs(U_ref[0] - verdict.U[0]) > 1e-6


def test_a_switch_then_a_run_that_ends_before_the_horizon(design):
    # N = 800, 3 N*m, a box x1 state (the first of seed 105's box states) whose optimum is 11 steps at +limit, one
    # free step, 185 steps at -limit, then the free LQR tail: no one-switch family has that shape, and only the long
    # one-per-run stage found it (308 working sets). The run-end search must find it, and the referee certify it.
    horizon, limit = 800, 3.0
    x = np.array([0.0041458600080463365, 0.07371896632218873, -0.01209811633660129, 0.0010056512654631645])
    qp = make_qp(design, limit, horizon)
    U, working, info = qp.solve(x)
    assert info.method == "switch+run end", info
    expected = np.zeros(horizon, dtype=np.int8)
    expected[:11], expected[12:197] = 1, -1
    assert np.array_equal(working, expected)
    referee = Referee.from_program(MpcProblem(design=dataclasses.replace(design, torque_limit=limit), horizon=horizon))
    verdict = referee.check(x, working, cross_check=False)
    assert verdict.certified and abs(verdict.U[0] - U[0]) <= 1e-9
