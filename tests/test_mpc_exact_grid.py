"""The exact MPC (acrobot_drake.qp.exact) at the ends of the range it is held to: horizons 25 and 800, torque
limits 1 and 10 N*m, cold and warm, on boxes around upright and fallen states (the grid of
acrobot_drake.bench.exact, on fewer states). Also the O(runs) recursion against the step-by-step one, and the
O(1) test that lets the saturated plans be tried first. No timing here."""

import dataclasses

import numpy as np
import pytest
from exact_qp import make_qp, sum_v2
from numba import njit

from acrobot_drake.bench.exact import grid_states
from acrobot_drake.bench.state_sets import box_states, fallen_states
from acrobot_drake.qp import ReferenceMpcProblem

#: The project's exactness bound on |u - u_ref|, N*m.
TOLERANCE = 1e-6

CORNERS = [(25, 1.0), (25, 10.0), (800, 1.0), (800, 10.0)]


def _states(seed):
    rng = np.random.default_rng(seed)
    # Two per box of BOX_FACTORS (x1 .. x20) and three fallen states.
    return np.vstack([grid_states(rng, "boxes", 8), fallen_states(rng, 3)])


@pytest.mark.parametrize("horizon,limit", CORNERS)
def test_zero_fallbacks_and_the_reference_at_the_corners(design, horizon, limit):
    # Every answer certified by the full QP's KKT conditions (recomputed by the public kkt()), within the limit.
    # Against the reference (Clarabel on the sparse program, polished and KKT-checked) wherever it certified its
    # plan: the first inputs agree to 1e-6 N*m. Where it did not but returned a feasible plan, ours costs no
    # more (1e-9 relative: the costs reach ~1e40 at N = 800 and rounding is relative).
    qp = make_qp(design, limit, horizon)
    reference = ReferenceMpcProblem(design=dataclasses.replace(design, torque_limit=limit), horizon=horizon)
    states = _states(horizon + int(limit))
    compared = 0
    for x in states:
        U, working, info = qp.solve(x)
        assert not info.fallback, (horizon, limit, x, info.status)
        assert qp.certified(qp.kkt(x, U, working))
        assert np.abs(U).max() <= limit * (1 + 1e-12)
        U_ref = reference.solve(x)
        if U_ref is not None and reference.last_polished:
            compared += 1
            assert abs(U[0] - U_ref[0]) <= TOLERANCE, (horizon, limit, x)
        elif U_ref is not None and np.abs(U_ref).max() <= limit * (1 + 1e-9):
            assert sum_v2(design, x, U) <= sum_v2(design, x, U_ref) * (1 + 1e-9)
    # The reference certifies every state at N = 25, but at N = 800 only some (1 of 11 at 1 N*m: measured).
    assert compared == len(states) if horizon == 25 else compared >= 1


@pytest.mark.parametrize("horizon,limit", CORNERS)
def test_warm_equals_cold_at_the_corners(design, horizon, limit):
    # Warm starts from the previous state's working set, along a sequence of unrelated states (so every warm
    # start is a wrong one, the worst case for a warm-started solver) and along a short rollout of the plan
    # (the closed-loop case): the same u_0 as a cold solve (1e-9 N*m: one strictly convex QP, one optimum; the
    # two paths differ only by rounding), never a fallback. The whole plans agree too at N = 25; at N = 800 one
    # of these 16 states has two certified plans whose switch differs by one step late in the horizon (step 250
    # of 800; the costs differ by 1.5e-4 relative, u_0 agrees): there the certificate cannot tell them apart in
    # double precision (see the module docstring's known limits).
    qp = make_qp(design, limit, horizon)
    rng = np.random.default_rng(7)
    unrelated = np.vstack([box_states(rng, 4, 1), box_states(rng, 4, 10), fallen_states(rng, 2)])
    x = box_states(rng, 1, 3)[0]
    rollout = []
    for _ in range(6):
        rollout.append(x)
        U, _, _ = qp.solve(x)
        x = design.model.Ad @ x + design.model.Bd[:, 0] * U[0]
    plans_differ = 0
    for states in (unrelated, np.array(rollout)):
        working = None
        for x in states:
            U_warm, working, info_warm = qp.solve(x, working)
            U_cold, _, info_cold = qp.solve(x)
            assert not info_warm.fallback and not info_cold.fallback
            assert abs(U_warm[0] - U_cold[0]) <= 1e-9 * max(1.0, limit)
            plans_differ += int(np.abs(U_warm - U_cold).max() > 1e-9 * max(1.0, limit))
    assert plans_differ == 0 if horizon == 25 else plans_differ <= 1


def test_the_certificate_ignores_the_tails_rounding(design):
    # N = 400, 1 N*m, a box x3 state whose optimum is the LQR plan (cost ~1e-10 in sum v^2). The plan of the
    # working set below (15 steps at -1, 40 at +1, 181 at -1, then the free LQR tail; the earlier solver returned it
    # warm-started, certified) costs ~1e2 and has 40 held steps with wrong-signed multipliers (|grad| 17-130).
    # The plain adjoint test passes it (dual 2e-10 relative, under the earlier tolerance 1e-9) because it carries the
    # tail's rounding back through A^T over 163 steps into its scale; the certificate, which takes the tail's
    # adjoint as zero (the optimum's), must reject it.
    from acrobot_drake.qp.exact import _kkt

    horizon, limit = 400, 1.0
    qp = make_qp(design, limit, horizon)
    rng = np.random.default_rng(7)
    x = np.vstack([box_states(rng, 6, 1), box_states(rng, 6, 3)])[6]
    working = np.zeros(horizon, dtype=np.int8)
    working[1:16], working[16:56], working[56:237] = -1, 1, -1
    U = qp.plan_for(x, working)
    grad, scale = np.empty(horizon), np.empty(horizon)
    primal, stat, dual = _kkt(qp.A, qp.B, qp.K, qp.weight, x, U, working, limit, grad, scale)
    assert primal <= qp.tol_p and stat <= qp.tol_s and dual <= 1e-9  # fooled, at the earlier dual tolerance 1e-9
    assert not qp.certified(qp.kkt(x, U, working))
    U_opt, W_opt, info = qp.solve(x)
    assert qp.certified(qp.kkt(x, U_opt, W_opt))
    assert sum_v2(design, x, U) > 1e6 * sum_v2(design, x, U_opt)


# The step-by-step recursion over every step of the horizon (what the solver did before it crossed runs of held
# steps in one step): the reference the runs recursion is checked against.
@njit(cache=True)
def _riccati(A, B, K, Ac, w, x0, working, limit, top, Ps, ps, U, G, bb, hh):
    """The plan U (N,) with the held inputs at +-limit and the free ones optimal.

    Backward: the cost-to-go from step k, over v_k .. v_{N-1}, is x^T P_k x + 2 p_k^T x + const, kept in
    Ps (N + 1, 4, 4) and ps (N + 1, 4); P = p = 0 after the last held step (there v = 0). A held step (u = c) has
    v = c + K x and x+ = A x + B c; a free one chooses v with x+ = Ac x + B v. Only steps ``top`` .. 0 are
    recomputed: the caller guarantees that W is unchanged beyond ``top`` since Ps[top + 1], ps[top + 1] were
    computed (``top = N - 1`` recomputes all). Forward: the free v_k = -(G_k x_k + bb_k) / hh_k, u_k = v_k - K x_k.
    """
    N = working.shape[0]
    n = 4  # the state dimension
    last = -1
    for k in range(N - 1, -1, -1):
        if working[k] != 0:
            last = k
            break
    if top > last:
        for k in range(last + 1, top + 2):
            for i in range(n):
                ps[k, i] = 0.0
                for j in range(n):
                    Ps[k, i, j] = 0.0
        top = last
    PB = np.empty(n)
    T = np.empty((n, n))
    g = np.empty(n)
    for k in range(top, -1, -1):
        P = Ps[k + 1]
        p = ps[k + 1]
        Pn = Ps[k]
        pn = ps[k]
        for i in range(n):
            t = 0.0
            for j in range(n):
                t += P[i, j] * B[j]
            PB[i] = t
        if working[k] != 0:
            c = working[k] * limit
            # P <- w K K^T + A^T P A ; p <- w c K + A^T (P B c + p)
            for i in range(n):
                for j in range(n):
                    t = 0.0
                    for m in range(n):
                        t += P[i, m] * A[m, j]
                    T[i, j] = t
            for i in range(n):
                for j in range(i, n):
                    t = w * K[i] * K[j]
                    for m in range(n):
                        t += A[m, i] * T[m, j]
                    Pn[i, j] = t
                    Pn[j, i] = t
            for i in range(n):
                t = w * c * K[i]
                for m in range(n):
                    t += A[m, i] * (PB[m] * c + p[m])
                pn[i] = t
        else:
            h = w
            b = 0.0
            for i in range(n):
                h += B[i] * PB[i]
                b += B[i] * p[i]
            for j in range(n):
                t = 0.0
                for m in range(n):
                    t += PB[m] * Ac[m, j]
                g[j] = t
                G[k, j] = t
            bb[k] = b
            hh[k] = h
            for i in range(n):
                for j in range(n):
                    t = 0.0
                    for m in range(n):
                        t += P[i, m] * Ac[m, j]
                    T[i, j] = t
            for i in range(n):
                for j in range(i, n):
                    t = -g[i] * g[j] / h
                    for m in range(n):
                        t += Ac[m, i] * T[m, j]
                    Pn[i, j] = t
                    Pn[j, i] = t
            for i in range(n):
                t = -g[i] * b / h
                for m in range(n):
                    t += Ac[m, i] * p[m]
                pn[i] = t
    x = x0.copy()
    xn = np.empty(n)
    for k in range(N):
        Kx = 0.0
        for i in range(n):
            Kx += K[i] * x[i]
        if working[k] != 0:
            u = working[k] * limit
        elif k > last:
            u = -Kx
        else:
            t = bb[k]
            for i in range(n):
                t += G[k, i] * x[i]
            u = -t / hh[k] - Kx
        U[k] = u
        for i in range(n):
            t = B[i] * u
            for j in range(n):
                t += A[i, j] * x[j]
            xn[i] = t
        for i in range(n):
            x[i] = xn[i]


@pytest.mark.parametrize("horizon", [25, 200, 800])
def test_runs_recursion_equals_the_stepwise_one(design, horizon):
    # The plan for a working set, computed by crossing each held run in one step (plan_for) and by the plain
    # step-by-step recursion (_riccati): two computations of the same restricted optimum. Random working sets
    # (many short runs of both signs) and the solver's own; 1e-9 relative to the plan's size (measured 3e-12:
    # rounding only, in powers of the unstable A up to A^800).
    qp = make_qp(design, 3.0, horizon)
    rng = np.random.default_rng(3)
    worst = 0.0
    for x in box_states(rng, 6, 3):
        _, optimal, _ = qp.solve(x)
        held = rng.integers(-1, 2, horizon).astype(np.int8)
        random_set = np.where(rng.random(horizon) < 0.5, held, 0).astype(np.int8)
        for working in (optimal, random_set):
            U_runs = qp.plan_for(x, working)
            U_step = np.empty(horizon)
            G, bb, hh = np.empty((horizon, 4)), np.empty(horizon), np.empty(horizon)
            Ps, ps = np.zeros((horizon + 1, 4, 4)), np.zeros((horizon + 1, 4))
            _riccati(qp.A, qp.B, qp.K, qp.Ac, qp.weight, x, working, 3.0, horizon - 1, Ps, ps, U_step, G, bb, hh)
            worst = max(worst, np.abs(U_runs - U_step).max() / max(1.0, np.abs(U_step).max()))
            assert np.all(U_runs[working != 0] == working[working != 0] * 3.0)
    assert worst <= 1e-9


@pytest.mark.parametrize("horizon,limit", [(25, 1.0), (200, 3.0), (800, 10.0)])
def test_saturated_plans_are_found_first(design, horizon, limit):
    # On fallen states the whole horizon at one bound is often the optimum. Where its certificate passes (checked
    # here directly), the solver must answer with it after at most its two certificates: so the O(1) necessary
    # test in front of them never rejects a plan that certifies.
    qp = make_qp(design, limit, horizon)
    found = 0
    for x in fallen_states(np.random.default_rng(5), 12):
        for sign in (1, -1):
            working = np.full(horizon, sign, dtype=np.int8)
            if qp.certified(qp.kkt(x, np.full(horizon, sign * limit), working)):
                found += 1
                U, W, info = qp.solve(x)
                assert info.method == "saturated" and info.iterations <= 2
                assert np.array_equal(W, working)
    assert found >= 3


def test_a_wrong_warm_start_falls_back_to_the_cold_stages(design):
    # N = 800, 1 N*m: the third state of a sequence of unrelated states (seed 139: four box x1 states, ...), warm-
    # started from the second's working set. Before the cold stages followed a failed warm primal-dual stage, this
    # solve went through every stage to DAQP (64 working sets; measured 65 ms CPU) while the cold solve of the same
    # state needed 16. Now it must be answered before DAQP, with the cold solve's working set.
    from acrobot_drake.bench.state_sets import spinning_states

    horizon, limit = 800, 1.0
    qp = make_qp(design, limit, horizon)
    rng = np.random.default_rng(139)
    states = np.vstack(
        [
            box_states(rng, 4, 1),
            box_states(rng, 6, 10),
            box_states(rng, 4, 3),
            fallen_states(rng, 2),
            spinning_states(rng, 2),
        ]
    )
    working = None
    for x in states[:3]:
        U, working, info = qp.solve(x, working)
    assert not info.fallback and info.method != "daqp", info
    U_cold, W_cold, info_cold = qp.solve(states[2])
    assert np.array_equal(working, W_cold) and info_cold.method != "daqp"
