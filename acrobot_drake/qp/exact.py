"""Exact linear MPC at every state: active sets solved by a Riccati recursion, certified by the KKT conditions.

The QP is the one :class:`acrobot_drake.qp.MpcProblem` states as a MathematicalProgram (public order,
x in rad and rad/s, u in N*m)::

    minimise   sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T S x_N + sum_{k=0}^{N-1} R u_k^2
    subject to x_{k+1} = Ad x_k + Bd u_k,  x_0 = the measured state,  |u_k| <= torque_limit

with S the DARE solution (the terminal cost ``"dare"``). :func:`qp_arrays_from_program` reads (Ad, Bd, Q, R, S,
limit, N) back from that program's bindings, so the program stays the single source of truth, and
:class:`ExactMpcQp` is built from plain arrays.

**How a plan is computed.** A *working set* W says, per step, whether u_k is held at -limit, free or held at
+limit (an int8 array in {-1, 0, +1}). For a given W the QP restricted to it (the held inputs fixed, the free ones
optimised, no inequality) is an LQ problem with some inputs prescribed; a backward Riccati recursion over the
free inputs solves it exactly with 4x4 algebra, in the pre-stabilised variables v_k = u_k + K x_k (whose cost is
x_0^T S x_0 + (R + Bd^T S Bd) sum v_k^2, so the recursion starts from zero after the last held step and the tail
of the plan is exactly the LQR's). A run of m held steps is crossed in one step of the recursion, with A^m and
three other sums precomputed per m (:func:`_run_tables`), so the backward pass costs O(free steps + runs), not
O(N) (2 us against 18 us at N = 200); the forward pass stays step by step (see :func:`_riccati_runs`).
No dense factorisation is formed, so nothing squares cond(L_W) (Drake's equality-constrained QP solver, used by
:class:`~acrobot_drake.qp.ActiveSetMpcProblem`, does).

**Which working set.** In order, each stage's plan returned only if the certificate below passes:

1. The LQR plan, if F x0 respects the limit (W empty; 84% of closed-loop steps): one rollout, one certificate.
2. Cold (or from a saturated warm start): the whole horizon at one bound, then at the other, behind an O(1)
   necessary test on the last step's multiplier (most fallen and spinning states; one certificate, no
   recursion).
3. Primal-dual active-set iterations (violated free steps join W, held steps whose multiplier has the wrong sign
   leave, all at once; at most 6), from the caller's previous W shifted by one step (warm) or from the steps where
   the LQR plan breaks the limit (cold). Usually 1-3 iterations near upright; they cycle on long saturated plans.
   If a warm start fails here, the cold start's stages 2-4 run next (a push, or a warm start from an unrelated
   state: at N = 800 the warm path otherwise reached DAQP, 34-65 ms, where the cold one took < 0.6 ms).
4. A few (10) "one-per-run" iterations from the same start: violated free steps join, and in each run of steps
   held at one bound only the step with the largest wrong multiplier leaves.
5. A search over one switch (:meth:`ExactMpcQp._switch_search`, compiled): a run at one bound, one free step,
   then free steps or a run at the other bound, bisected on the switching step (the shape of most unrecoverable
   plans); then primal-dual iterations from each family's closest in-bounds probe (a switch found, the tail off).
   Then, from the closest probes of the families with a second run, a bisection over that run's end, freeing the
   steps after it (:meth:`ExactMpcQp._run_end_search`: a switch, a run at the other bound, the LQR tail).
6. The rest of the one-per-run iterations (up to 2 N + 10 in all).
7. DAQP (a dual active-set QP solver in C) on the condensed pre-stabilised QP proposes a W, polished by the
   recursion.

Only if all fail does :meth:`ExactMpcQp.solve` return ``U = None`` with ``info.fallback = True``: a plan is never
returned unless it passed the certificate. (Bertsekas' projected Newton method with this recursion was tried
for stage 6 and dropped: 50-800 iterations on these states, its clipped Newton steps being tiny.)

**The certificate (every answer, compiled: :func:`_certify`).** Independently of the recursion, the returned
plan U is rolled out through the dynamics, v_k = u_k + K x_k, and the gradient of the full QP's cost w.r.t.
every u_j is computed by an adjoint pass; then: every |u_k| <= limit (primal, 1e-9 relative), the gradient
vanishes on the free steps (stationarity, relative to the rounding scale of its own terms) and has the sign of a
valid multiplier on the held steps (dual feasibility). Those are the KKT conditions of the convex QP, so a
certified plan is its unique optimum (up to the tolerances). Two refinements make the test hold at long horizons:

- After the last held step the adjoint is taken as zero (the optimum's v and adjoint vanish there exactly) and
  the tail is tested for v = 0: carried back through the unstable A^T, the tail's rounding otherwise swamps the
  multipliers (measured on the earlier solver: warm and cold answers 0.1-20 N*m apart in u_0, both "certified", on 8
  of 110 states at N = 400-800; :func:`_kkt_head`).
- Where a free step precedes a long held run, the cost's curvature in that step is huge (~1e41 at N = 800) and
  rounding of u alone breaks the relative tests; then a Newton refinement on up to 8 free steps decides, also
  when only the multipliers fail by less than 1e-6 relative (:meth:`ExactMpcQp.kkt`).

**Why this and not DAQP alone.** DAQP is the well-kept library that fits this QP best (and it is kept as the last
proposer and as a benchmark peer): its proposed active sets were right on every state tried. But it adds one
constraint per iteration, 200-400 iterations on long saturated plans, 5-14 ms per solve here at N = 200; the
recursion inside the stages above is both the exact polish and 10-100x faster. The loops are compiled with numba
(a well-kept JIT compiler for numpy code): in plain Python one 4x4 recursion over N = 200 costs ~1 ms.

**Marginal certificates (measured with the 100-digit referee, :mod:`acrobot_drake.qp.referee`).** Where a free step
sits before a long held run, the plan's multipliers are differences of huge terms (the cost's curvature in u_10 is
1.0e42 at N = 800, 3 N*m; the double plan's u_10 is 1.0e-14 N*m, 45 ulp, from the exact restricted optimum), so
the double certificate cannot always decide them. The QP itself is decided by its data: perturbing x0 by 1e-14
relative moves the referee's multipliers by at most 368 against magnitudes 1e8-1e13. On the earlier solver, warm/cold
cross-checks at N = 800, 3 N*m (``analysis/exact_referee.py``: sequences of unrelated states) found 4 states where
the one-per-run iterations returned, certified, a plan with a spurious 15-step run at the opposite bound near step
250: the referee finds its multiplier at that run's first step wrong-signed (-1.1e13 to -3.9e13) and its cost
2.3-5.8% above the optimum's. Each passed with a wrong-signed multiplier just under the tolerance (relative
5.7e-13 to 1e-12 against 1e-12); of 648 other answers at N = 200-800, 645 had no wrong-signed multiplier at all
and 3 had 4e-13-6e-13 (the one the referee checked, N = 400, was right). So a certificate with any wrong-signed
multiplier is *provisional*: :meth:`ExactMpcQp.solve` goes on through the cheap stages (saturated, primal-dual,
one-per-run, switch search; not the long one-per-run tail nor DAQP) and returns the certified plan of lowest cost
(the program's objective by a rollout with compensated summation, :meth:`ExactMpcQp.cost`), stopping at the first
certificate with no wrong-signed multiplier. The cost decides where the certificate cannot: at the state above
the double cost of the right plan is 0.05% off the exact optimum's, the wrong plan 2.9% above it.

**Known limits (measured).** On the benchmark's grid (N in 25, 100, 400, 800; 1, 3 and 10 N*m; cold boxes,
fallen and spinning states, ``python -m acrobot_drake.bench.exact --grid-only --grid-count 40``) no state fell back
and every solve took at most 0.86 ms CPU (p99 0.75-0.83 ms at N = 800; noisy, shared machine). After the rule
above, 178 answers at N = 400 and 800 (warm along sequences of unrelated states and cold; box, fallen and spinning
states) were all certified by the referee, with u_0 equal to the referee's to 1e-9 N*m, and warm and cold gave the
same working set at every state. Where the reference's own polish succeeded on stiff plans it has the same W as
this solver but the larger error: on the 2.5 N*m closed loop (t = 4.8 s) it is 2.5e-6 N*m from the referee's u_0,
this solver 1e-13.

The instance holds only constants; the working set is the caller's to keep (e.g. in a Drake Context).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from numba import njit

#: State dimension, a compile-time constant of the compiled loops (4x4 algebra unrolled).
_NX = 4

#: Status codes of the compiled loops.
_CERTIFIED, _MAX_ITER, _CYCLE, _INEXACT = 1, -1, -2, -3

#: At most this many free steps are refined by Newton's method in the certificate (:func:`_certify`).
_MAX_STIFF = 8
#: The certificate refines a plan whose multipliers alone fail only if the worst is below this (relative, as
#: ``tol_dual``): a rounding-level error propagated from a stiff free step; a larger one is a wrong working set.
_REFINE_DUAL = 1e-6

#: The refined gradient g + H d is tested against tol_dual * (scale + this * |d| |H|): the Newton term's rounding
#: (~1e-13 |d| |H| over 800 steps) may pass, but not tol_dual of its whole size. Measured at N = 800 (1 N*m): with
#: 1 here, plans 1 N*m off the optimum and 1e7 times its cost passed the test on a 1e-15 N*m Newton step.
_REFINED_ROUNDING = 1e-4

_STATUS_TEXT = {
    _MAX_ITER: "iteration cap",
    _CYCLE: "working set repeated",
    _INEXACT: "recursion inexact (stationarity not met)",
}


@njit(cache=True)
def _lqr_rollout(A, B, K, x0, U):  # pragma: no cover - compiled
    """The LQR plan u_k = -K x_k, x_{k+1} = A x_k + B u_k, into U (N,): by the same operations as the
    certificate's rollout, so that its v_k = u_k + K x_k vanish to rounding (F x0 differs from it by rounding,
    which that rollout amplifies through the unstable A: 3e-8 N*m of "shift" at N = 200, over the 3e-9 bound)."""
    n = _NX
    x = x0.copy()
    xn = np.empty(n)
    for k in range(U.shape[0]):
        Kx = 0.0
        for i in range(n):
            Kx += K[i] * x[i]
        u = -Kx
        U[k] = u
        for i in range(n):
            t = B[i] * u
            for j in range(n):
                t += A[i, j] * x[j]
            xn[i] = t
        for i in range(n):
            x[i] = xn[i]


def _run_tables(A: np.ndarray, B: np.ndarray, K: np.ndarray, w: float, N: int) -> np.ndarray:
    """The constants that let :func:`_riccati_runs` cross a run of m held steps in one step, (N + 1, 4, 10).

    Per m = 0 .. N: [:, :, 0:4] = A^m; [:, :, 4:8] = M_m = sum_{j<m} (A^T)^j w K K^T A^j (the cost-to-go's
    matrix after m held steps from zero); [:, :, 8] = g_m = sum_{j<m} A^j B (the state's response to m held
    inputs of 1 N*m); [:, :, 9] = q_m, the cost-to-go's vector after m held steps at 1 N*m from zero
    (q_{m+1} = A^T (M_m B + q_m) + w K).
    """
    n = A.shape[0]
    out = np.zeros((N + 1, n, 2 * n + 2))
    power = np.eye(n)
    M = np.zeros((n, n))
    g = np.zeros(n)
    q = np.zeros(n)
    for m in range(N + 1):
        out[m, :, 0:n] = power
        out[m, :, n : 2 * n] = M
        out[m, :, 2 * n] = g
        out[m, :, 2 * n + 1] = q
        q = A.T @ (M @ B + q) + w * K
        M = A.T @ M @ A + w * np.outer(K, K)
        M = 0.5 * (M + M.T)
        g = g + power @ B
        power = A @ power
    return out


@njit(cache=True)
def _riccati_runs(A, B, K, Ac, w, x0, working, limit, tables, F, U, G, bb, hh):  # pragma: no cover - compiled
    """The plan U (N,) with the held inputs at +-limit and the free ones optimal, crossing every run of
    held steps in one step with the constants of :func:`_run_tables`: O(free steps + runs), not O(N).

    Over a run of m steps held at c, from the cost-to-go (P, p) after it: P <- (A^m)^T P A^m + M_m,
    p <- (A^m)^T (P g_m c + p) + c q_m. The forward pass goes step by step (see there). After the last held step
    the plan is the LQR's, u_k = -K x_k. A free step k writes its feedback row G[k], bb[k] and hh[k] (the
    cost-to-go's curvature in v_k), which the certificate's refinement reads. The plain step-by-step recursion it
    replaces is kept by tests/test_mpc_exact_grid.py as an independent check of it.
    ``F`` is unused (kept for the signature).
    """
    N = working.shape[0]
    n = _NX
    last = -1
    for k in range(N - 1, -1, -1):
        if working[k] != 0:
            last = k
            break
    P = np.zeros((n, n))
    p = np.zeros(n)
    Pn = np.empty((n, n))
    pn = np.empty(n)
    T = np.empty((n, n))
    PB = np.empty(n)
    g = np.empty(n)
    t1 = np.empty(n)
    k = last
    while k >= 0:
        s = working[k]
        if s != 0:
            a = k
            while a > 0 and working[a - 1] == s:
                a -= 1
            m = k - a + 1
            c = s * limit
            Am = tables[m, :, 0:n]
            # t1 = P g_m c + p
            for i in range(n):
                t = p[i]
                for j in range(n):
                    t += P[i, j] * tables[m, j, 2 * n] * c
                t1[i] = t
            for i in range(n):
                for j in range(n):
                    t = 0.0
                    for l in range(n):
                        t += P[i, l] * Am[l, j]
                    T[i, j] = t
            for i in range(n):
                for j in range(i, n):
                    t = tables[m, i, n + j]
                    for l in range(n):
                        t += Am[l, i] * T[l, j]
                    Pn[i, j] = t
                    Pn[j, i] = t
            for i in range(n):
                t = c * tables[m, i, 2 * n + 1]
                for l in range(n):
                    t += Am[l, i] * t1[l]
                pn[i] = t
            k = a - 1
        else:
            for i in range(n):
                t = 0.0
                for j in range(n):
                    t += P[i, j] * B[j]
                PB[i] = t
            h = w
            b = 0.0
            for i in range(n):
                h += B[i] * PB[i]
                b += B[i] * p[i]
            for j in range(n):
                t = 0.0
                for l in range(n):
                    t += PB[l] * Ac[l, j]
                g[j] = t
                G[k, j] = t
            bb[k] = b
            hh[k] = h
            for i in range(n):
                for j in range(n):
                    t = 0.0
                    for l in range(n):
                        t += P[i, l] * Ac[l, j]
                    T[i, j] = t
            for i in range(n):
                for j in range(i, n):
                    t = -g[i] * g[j] / h
                    for l in range(n):
                        t += Ac[l, i] * T[l, j]
                    Pn[i, j] = t
                    Pn[j, i] = t
            for i in range(n):
                t = -g[i] * b / h
                for l in range(n):
                    t += Ac[l, i] * p[l]
                pn[i] = t
            k -= 1
        for i in range(n):
            p[i] = pn[i]
            for j in range(n):
                P[i, j] = Pn[i, j]
    # Forward, on scalars (registers), each sum in the order of the plain loops (t = first term; t += ...).
    a00, a01, a02, a03 = A[0, 0], A[0, 1], A[0, 2], A[0, 3]
    a10, a11, a12, a13 = A[1, 0], A[1, 1], A[1, 2], A[1, 3]
    a20, a21, a22, a23 = A[2, 0], A[2, 1], A[2, 2], A[2, 3]
    a30, a31, a32, a33 = A[3, 0], A[3, 1], A[3, 2], A[3, 3]
    k0, k1, k2, k3 = K[0], K[1], K[2], K[3]
    b0, b1, b2, b3 = B[0], B[1], B[2], B[3]
    x0_, x1_, x2_, x3_ = x0[0], x0[1], x0[2], x0[3]
    for k in range(N):
        s = working[k]
        if s != 0:
            # Step by step, as the certificate's rollout does: a jump x <- A^m x + g_m c would differ from it by
            # rounding, which the unstable A amplifies over a long free tail (by ~1e21 over 800 steps).
            u = s * limit
        elif k > last:
            # The LQR tail, rolled out step by step: u_k = -K x_k of the same x that the certificate's rollout
            # (through the unstable A) recomputes, so v_k = 0 exactly (u_{k+j} = F_j x_k would differ by
            # rounding, which that rollout amplifies by ~1e21 over 800 steps).
            u = -(0.0 + k0 * x0_ + k1 * x1_ + k2 * x2_ + k3 * x3_)
        else:
            Kx = 0.0 + k0 * x0_ + k1 * x1_ + k2 * x2_ + k3 * x3_
            t = bb[k] + G[k, 0] * x0_ + G[k, 1] * x1_ + G[k, 2] * x2_ + G[k, 3] * x3_
            u = -t / hh[k] - Kx
        U[k] = u
        n0 = b0 * u + a00 * x0_ + a01 * x1_ + a02 * x2_ + a03 * x3_
        n1 = b1 * u + a10 * x0_ + a11 * x1_ + a12 * x2_ + a13 * x3_
        n2 = b2 * u + a20 * x0_ + a21 * x1_ + a22 * x2_ + a23 * x3_
        n3 = b3 * u + a30 * x0_ + a31 * x1_ + a32 * x2_ + a33 * x3_
        x0_, x1_, x2_, x3_ = n0, n1, n2, n3


@njit(cache=True)
def _kkt(A, B, K, w, x0, U, working, limit, grad, scale):  # pragma: no cover - compiled
    """The full QP's KKT residuals of the plan U under the working set (independent of the recursion).

    Rolls U out through x+ = A x + B u, v_k = u_k + K x_k, and computes the cost's gradient w.r.t. u_j,
    grad_j = 2 w (v_j + B^T mu_{j+1}) with mu_j = K v_j + A^T mu_{j+1} (the adjoint of v's dependence on u), and
    ``scale`` the same sums in absolute values, from |u_k| + |K| |x_k| on (their rounding scale).

    Returns:
        (primal, stationarity, dual): max over steps of (|u_k| - limit)+ in N*m on free steps and |u_k - s_k
        limit| on held ones; |grad_j| / scale_j on free steps; the wrong-signed part of grad_j / scale_j on held
        steps (held at +limit needs grad_j <= 0, at -limit grad_j >= 0).
    """
    N = U.shape[0]
    n = _NX
    v = np.empty(N)
    va = np.empty(N)
    x = x0.copy()
    xn = np.empty(n)
    for k in range(N):
        s = U[k]
        sa = abs(U[k])
        for i in range(n):
            s += K[i] * x[i]
            sa += abs(K[i] * x[i])
        v[k] = s
        va[k] = sa
        for i in range(n):
            t = B[i] * U[k]
            for j in range(n):
                t += A[i, j] * x[j]
            xn[i] = t
        for i in range(n):
            x[i] = xn[i]
    mu = np.zeros(n)
    mua = np.zeros(n)
    mn = np.empty(n)
    man = np.empty(n)
    primal = 0.0
    stat = 0.0
    dual = 0.0
    for j in range(N - 1, -1, -1):
        bm = 0.0
        bma = 0.0
        for i in range(n):
            bm += B[i] * mu[i]
            bma += abs(B[i]) * mua[i]
        gj = 2.0 * w * (v[j] + bm)
        sj = 2.0 * w * (va[j] + bma) + 1e-300
        grad[j] = gj
        scale[j] = sj
        s = working[j]
        if s == 0:
            e = abs(U[j]) - limit
            if e > primal:
                primal = e
            r = abs(gj) / sj
            if r > stat:
                stat = r
        else:
            e = abs(U[j] - s * limit)
            if e > primal:
                primal = e
            r = s * gj / sj
            if r > dual:
                dual = r
        for i in range(n):
            t = K[i] * v[j]
            ta = abs(K[i]) * va[j]
            for l in range(n):
                t += A[l, i] * mu[l]
                ta += abs(A[l, i]) * mua[l]
            mn[i] = t
            man[i] = ta
        for i in range(n):
            mu[i] = mn[i]
            mua[i] = man[i]
    return primal, stat, dual


@njit(cache=True)
def _kkt_head(A, B, K, w, x0, U, working, limit, grad, scale, last):  # pragma: no cover - compiled
    """The KKT residuals of :func:`_kkt` with the steps after ``last`` (the last held step) taken as the LQR tail.

    After the last held step the QP's optimum has v = 0 exactly (there the cost w sum v^2 is separable and no
    bound is active), and then the adjoint mu vanishes there too: the head's gradient does not depend on the
    tail. The plain adjoint instead carries the tail's rounding (v ~ 1e-16 |u|) back through the unstable A^T,
    ~1e17-fold over 800 steps, which swamps the head's multipliers (measured: plans 1-20 N*m off the optimum
    passed the plain test at N = 400-800). So here mu = 0 from step ``last`` + 1 on, the tail's stationarity is
    |v_j| / (|u_j| + |K| |x_j|), and the certificate is for the plan U~ with v = 0 on the tail: it differs from U
    only there, by at most ``shift`` = (1 + sum_m |K Ac^m B|) max_tail |v| N*m (u = F x0 + L v, L lower
    triangular with those entries), which :func:`_certify` adds to the primal residual and the step.

    Returns:
        (primal, stationarity, dual, shift).
    """
    N = U.shape[0]
    # 4x4 algebra on scalars (registers), each sum in the order t = first term; t += ... of the plain loops.
    a00, a01, a02, a03 = A[0, 0], A[0, 1], A[0, 2], A[0, 3]
    a10, a11, a12, a13 = A[1, 0], A[1, 1], A[1, 2], A[1, 3]
    a20, a21, a22, a23 = A[2, 0], A[2, 1], A[2, 2], A[2, 3]
    a30, a31, a32, a33 = A[3, 0], A[3, 1], A[3, 2], A[3, 3]
    k0, k1, k2, k3 = K[0], K[1], K[2], K[3]
    b0, b1, b2, b3 = B[0], B[1], B[2], B[3]
    v = np.empty(N)
    va = np.empty(N)
    x0_, x1_, x2_, x3_ = x0[0], x0[1], x0[2], x0[3]
    y0, y1, y2, y3 = b0, b1, b2, b3  # Ac^m B
    lnorm = 1.0
    for k in range(N):
        u = U[k]
        c0, c1, c2, c3 = k0 * x0_, k1 * x1_, k2 * x2_, k3 * x3_
        v[k] = u + c0 + c1 + c2 + c3
        va[k] = abs(u) + abs(c0) + abs(c1) + abs(c2) + abs(c3)
        n0 = b0 * u + a00 * x0_ + a01 * x1_ + a02 * x2_ + a03 * x3_
        n1 = b1 * u + a10 * x0_ + a11 * x1_ + a12 * x2_ + a13 * x3_
        n2 = b2 * u + a20 * x0_ + a21 * x1_ + a22 * x2_ + a23 * x3_
        n3 = b3 * u + a30 * x0_ + a31 * x1_ + a32 * x2_ + a33 * x3_
        x0_, x1_, x2_, x3_ = n0, n1, n2, n3
        if k > last:
            ky = 0.0 + k0 * y0 + k1 * y1 + k2 * y2 + k3 * y3
            lnorm += abs(ky)
            n0 = -b0 * ky + a00 * y0 + a01 * y1 + a02 * y2 + a03 * y3
            n1 = -b1 * ky + a10 * y0 + a11 * y1 + a12 * y2 + a13 * y3
            n2 = -b2 * ky + a20 * y0 + a21 * y1 + a22 * y2 + a23 * y3
            n3 = -b3 * ky + a30 * y0 + a31 * y1 + a32 * y2 + a33 * y3
            y0, y1, y2, y3 = n0, n1, n2, n3
    ab0, ab1, ab2, ab3 = abs(b0), abs(b1), abs(b2), abs(b3)
    ak0, ak1, ak2, ak3 = abs(k0), abs(k1), abs(k2), abs(k3)
    e00, e01, e02, e03 = abs(a00), abs(a01), abs(a02), abs(a03)
    e10, e11, e12, e13 = abs(a10), abs(a11), abs(a12), abs(a13)
    e20, e21, e22, e23 = abs(a20), abs(a21), abs(a22), abs(a23)
    e30, e31, e32, e33 = abs(a30), abs(a31), abs(a32), abs(a33)
    m0 = m1 = m2 = m3 = 0.0
    p0 = p1 = p2 = p3 = 0.0  # |mu| sums
    w2 = 2.0 * w
    primal = 0.0
    stat = 0.0
    dual = 0.0
    vtail = 0.0
    for j in range(N - 1, -1, -1):
        vj = v[j]
        vaj = va[j]
        if j > last:
            gj = w2 * vj
            sj = w2 * vaj + 1e-300
            grad[j] = gj
            scale[j] = sj
            e = abs(U[j]) - limit
            if e > primal:
                primal = e
            r = abs(gj) / sj
            if r > stat:
                stat = r
            if abs(vj) > vtail:
                vtail = abs(vj)
            continue
        bm = 0.0 + b0 * m0 + b1 * m1 + b2 * m2 + b3 * m3
        bma = 0.0 + ab0 * p0 + ab1 * p1 + ab2 * p2 + ab3 * p3
        gj = w2 * (vj + bm)
        sj = w2 * (vaj + bma) + 1e-300
        grad[j] = gj
        scale[j] = sj
        s = working[j]
        if s == 0:
            e = abs(U[j]) - limit
            if e > primal:
                primal = e
            r = abs(gj) / sj
            if r > stat:
                stat = r
        else:
            e = abs(U[j] - s * limit)
            if e > primal:
                primal = e
            r = s * gj / sj
            if r > dual:
                dual = r
        n0 = k0 * vj + a00 * m0 + a10 * m1 + a20 * m2 + a30 * m3
        n1 = k1 * vj + a01 * m0 + a11 * m1 + a21 * m2 + a31 * m3
        n2 = k2 * vj + a02 * m0 + a12 * m1 + a22 * m2 + a32 * m3
        n3 = k3 * vj + a03 * m0 + a13 * m1 + a23 * m2 + a33 * m3
        q0 = ak0 * vaj + e00 * p0 + e10 * p1 + e20 * p2 + e30 * p3
        q1 = ak1 * vaj + e01 * p0 + e11 * p1 + e21 * p2 + e31 * p3
        q2 = ak2 * vaj + e02 * p0 + e12 * p1 + e22 * p2 + e32 * p3
        q3 = ak3 * vaj + e03 * p0 + e13 * p1 + e23 * p2 + e33 * p3
        m0, m1, m2, m3 = n0, n1, n2, n3
        p0, p1, p2, p3 = q0, q1, q2, q3
    return primal, stat, dual, lnorm * vtail


@njit(cache=True)
def _column(A, B, K, w, s, last, out, v):  # pragma: no cover - compiled
    """Column ``s`` of the Hessian of the cost as :func:`_kkt_head` differentiates it (the adjoint taken as zero
    after ``last``), into ``out`` (N,): the gradient of a unit input at step s from x0 = 0, by the same operations
    as ``_kkt_head(A, B, K, w, 0, e_s, 0, inf, out, ., last)`` (so bit for bit its result) but without its rounding
    scales and skipping the steps before s, where the state and v are exactly zero. ``v`` (N,) is workspace."""
    N = out.shape[0]
    # 4x4 algebra on scalars (registers), in the order of _kkt_head's loops: t = 0; t += a_0 x_0; ... t += a_3 x_3.
    a00, a01, a02, a03 = A[0, 0], A[0, 1], A[0, 2], A[0, 3]
    a10, a11, a12, a13 = A[1, 0], A[1, 1], A[1, 2], A[1, 3]
    a20, a21, a22, a23 = A[2, 0], A[2, 1], A[2, 2], A[2, 3]
    a30, a31, a32, a33 = A[3, 0], A[3, 1], A[3, 2], A[3, 3]
    k0, k1, k2, k3 = K[0], K[1], K[2], K[3]
    b0, b1, b2, b3 = B[0], B[1], B[2], B[3]
    for k in range(s):
        v[k] = 0.0
    v[s] = 1.0
    x0, x1, x2, x3 = b0, b1, b2, b3
    for k in range(s + 1, N):
        v[k] = 0.0 + k0 * x0 + k1 * x1 + k2 * x2 + k3 * x3
        y0 = 0.0 + a00 * x0 + a01 * x1 + a02 * x2 + a03 * x3
        y1 = 0.0 + a10 * x0 + a11 * x1 + a12 * x2 + a13 * x3
        y2 = 0.0 + a20 * x0 + a21 * x1 + a22 * x2 + a23 * x3
        y3 = 0.0 + a30 * x0 + a31 * x1 + a32 * x2 + a33 * x3
        x0, x1, x2, x3 = y0, y1, y2, y3
    m0 = m1 = m2 = m3 = 0.0
    w2 = 2.0 * w
    for j in range(N - 1, -1, -1):
        vj = v[j]
        if j > last:
            out[j] = w2 * vj
            continue
        bm = 0.0 + b0 * m0 + b1 * m1 + b2 * m2 + b3 * m3
        out[j] = w2 * (vj + bm)
        n0 = k0 * vj + a00 * m0 + a10 * m1 + a20 * m2 + a30 * m3
        n1 = k1 * vj + a01 * m0 + a11 * m1 + a21 * m2 + a31 * m3
        n2 = k2 * vj + a02 * m0 + a12 * m1 + a22 * m2 + a32 * m3
        n3 = k3 * vj + a03 * m0 + a13 * m1 + a23 * m2 + a33 * m3
        m0, m1, m2, m3 = n0, n1, n2, n3


@njit(cache=True)
def _certify(A, B, K, w, x0, U, working, limit, tol_p, tol_s, tol_d, grad, scale):  # pragma: no cover - compiled
    """The KKT residuals of :func:`_kkt`, refined by Newton's method on a few free steps where rounding alone
    fails them (see :meth:`ExactMpcQp.kkt`); ``grad`` and ``scale`` then hold the refined gradient.

    Returns:
        (primal, stationarity, dual, step): step = max |d| N*m of the Newton step (0 without refinement, inf
        when more than :data:`_MAX_STIFF` free steps would need it).
    """
    N = U.shape[0]
    last = -1
    for k in range(N - 1, -1, -1):
        if working[k] != 0:
            last = k
            break
    primal, stat, dual, shift = _kkt_head(A, B, K, w, x0, U, working, limit, grad, scale, last)
    primal += shift
    if primal > tol_p or (stat <= tol_s and dual <= tol_d):
        return primal, stat, dual, shift
    if stat <= tol_s and dual > _REFINE_DUAL:
        return primal, stat, dual, shift
    stiff = np.empty(_MAX_STIFF, dtype=np.int64)
    m = 0
    for k in range(N):
        if working[k] == 0 and abs(grad[k]) > tol_s * scale[k]:
            if m == _MAX_STIFF:
                return primal, stat, dual, np.inf
            stiff[m] = k
            m += 1
    if m == 0:
        # Only multipliers fail: refine on the free steps with the largest relative gradients.
        nfree = 0
        for k in range(N):
            if working[k] == 0:
                nfree += 1
        if nfree == 0:
            return primal, stat, dual, shift
        free = np.empty(nfree, dtype=np.int64)
        rel = np.empty(nfree)
        i = 0
        for k in range(N):
            if working[k] == 0:
                free[i] = k
                rel[i] = -abs(grad[k]) / scale[k]
                i += 1
        order = np.argsort(rel)
        m = min(nfree, _MAX_STIFF)
        chosen = np.sort(free[order[:m]])
        for i in range(m):
            stiff[i] = chosen[i]
    columns = np.empty((m, N))
    col_scale = np.empty(N)
    for i in range(m):
        _column(A, B, K, w, stiff[i], last, columns[i], col_scale)
    H = np.empty((m, m))
    rhs = np.empty(m)
    for i in range(m):
        rhs[i] = -grad[stiff[i]]
        for j in range(m):
            H[i, j] = columns[j, stiff[i]]
    d = np.linalg.solve(H, rhs)
    step = shift
    for i in range(m):
        e = abs(U[stiff[i]] + d[i]) - limit + shift
        if e > primal:
            primal = e
        if abs(d[i]) > step:
            step = abs(d[i])
    stat = 0.0
    dual = 0.0
    for k in range(N):
        g = grad[k]
        sc = scale[k]
        for i in range(m):
            g += d[i] * columns[i, k]
            sc += _REFINED_ROUNDING * abs(d[i]) * abs(columns[i, k])
        grad[k] = g
        scale[k] = sc
        r = g / sc
        if working[k] == 0:
            if abs(r) > stat:
                stat = abs(r)
        elif working[k] * r > dual:
            dual = working[k] * r
    return primal, stat, dual, step


@njit(cache=True)
def _saturated(A, B, K, w, x0, limit, first, tol_p, tol_s, tol_d, U, working, grad, scale):  # pragma: no cover
    """The whole horizon held at ``first`` * limit, then at the other bound: the sign that certifies (0 if none),
    with its residuals; U and working hold that plan (compiled: one call for both certificates)."""
    N = U.shape[0]
    for sign in (first, -first):
        for k in range(N):
            U[k] = sign * limit
            working[k] = sign
        primal, stat, dual, step = _certify(A, B, K, w, x0, U, working, limit, tol_p, tol_s, tol_d, grad, scale)
        if primal <= tol_p and stat <= tol_s and dual <= tol_d and step <= tol_p:
            return sign, primal, stat, dual, step
    return 0, primal, stat, dual, step


@njit(cache=True)
def _active_set(
    A,
    B,
    K,
    Ac,
    w,
    x0,
    working,
    limit,
    max_iter,
    one_per_run,
    tol_p,
    tol_s,
    tol_d,
    tables,
    F,
    U,
    G,
    bb,
    hh,
    grad,
    scale,
    history,
):  # pragma: no cover - compiled
    """Active-set iterations on ``working`` (changed in place), each solved by the recursion and checked.

    Every free step beyond the limit joins W. Held steps whose multiplier has the wrong sign leave: all of them
    (``one_per_run`` False: the primal-dual active-set method, one or two iterations from a warm start, but it
    can cycle), or in each run of consecutive steps held at the same bound only the one with the largest wrong
    multiplier (True: slower, and it did not cycle on any state tried). ``history`` (max_iter, N) detects a
    repeated W.

    Returns:
        (status, iterations, primal, stationarity, dual, step): status 1 when U is certified (see :func:`_certify`).
    """
    N = working.shape[0]
    primal = np.inf
    stat = np.inf
    dual = np.inf
    step = np.inf
    hashes = np.empty(max_iter, dtype=np.int64)
    for it in range(max_iter):
        code = 0
        for k in range(N):
            code = code * 3 + working[k] + 1  # wraps around: a fingerprint, compared before the full sets
        hashes[it] = code
        for h in range(it):
            if hashes[h] != code:
                continue
            same = True
            for k in range(N):
                if history[h, k] != working[k]:
                    same = False
                    break
            if same:
                return _CYCLE, it, primal, stat, dual, step
        for k in range(N):
            history[it, k] = working[k]
        _riccati_runs(A, B, K, Ac, w, x0, working, limit, tables, F, U, G, bb, hh)
        primal, stat, dual, step = _certify(A, B, K, w, x0, U, working, limit, tol_p, tol_s, tol_d, grad, scale)
        if primal <= tol_p and stat <= tol_s and dual <= tol_d and step <= tol_p:
            return _CERTIFIED, it + 1, primal, stat, dual, step
        if stat > tol_s:
            return _INEXACT, it + 1, primal, stat, dual, step
        k = 0
        while k < N:
            s = working[k]
            if s == 0:
                if U[k] > limit + tol_p:
                    working[k] = 1
                elif U[k] < -limit - tol_p:
                    working[k] = -1
                k += 1
            elif not one_per_run:
                if s * grad[k] > tol_d * scale[k]:
                    working[k] = 0
                k += 1
            else:
                worst = -1
                worst_value = 0.0
                j = k
                while j < N and working[j] == s:
                    value = s * grad[j]
                    if value > tol_d * scale[j] and value > worst_value:
                        worst = j
                        worst_value = value
                    j += 1
                if worst >= 0:
                    working[worst] = 0
                k = j
    return _MAX_ITER, max_iter, primal, stat, dual, step


@njit(cache=True)
def _switch_search(
    A, B, K, Ac, w, x0, limit, first, tail, tol_p, tol_s, tol_d, tables, F, U, G, bb, hh, grad, scale, working, closest
):  # pragma: no cover - compiled
    """The one-switch search of :meth:`ExactMpcQp._switch_search`, compiled.

    Returns:
        (found, probes, has_closest): found True when ``U`` and ``working`` hold a certified plan (residuals in
        the last return values), ``closest`` the working set of the best in-bounds probe when has_closest.
    """
    N = working.shape[0]
    probes = 0
    best = N + 1
    lo = 0
    hi = N - 1
    primal = stat = dual = step = np.inf
    while lo <= hi:
        b = (lo + hi) // 2
        for k in range(N):
            working[k] = first if k < b else tail
        working[b] = 0
        _riccati_runs(A, B, K, Ac, w, x0, working, limit, tables, F, U, G, bb, hh)
        primal, stat, dual, step = _certify(A, B, K, w, x0, U, working, limit, tol_p, tol_s, tol_d, grad, scale)
        probes += 1
        if primal <= tol_p and stat <= tol_s and dual <= tol_d and step <= tol_p:
            return True, probes, best <= N, primal, stat, dual, step
        beyond_first = first * U[b] > limit + tol_p
        beyond_second = tail != 0 and tail * U[b] > limit + tol_p
        if beyond_first or beyond_second:
            if tail != 0:
                # The switch may have no free step: hold step b at the bound it crossed.
                working[b] = first if beyond_first else tail
                _riccati_runs(A, B, K, Ac, w, x0, working, limit, tables, F, U, G, bb, hh)
                primal, stat, dual, step = _certify(A, B, K, w, x0, U, working, limit, tol_p, tol_s, tol_d, grad, scale)
                probes += 1
                if primal <= tol_p and stat <= tol_s and dual <= tol_d and step <= tol_p:
                    return True, probes, best <= N, primal, stat, dual, step
            direction = 1 if beyond_first else -1
        else:
            count = 0
            later = False
            earlier = False
            for k in range(N):
                if working[k] * grad[k] > tol_d * scale[k]:
                    count += 1
                    if k > b:
                        later = True
                    elif k < b:
                        earlier = True
            if count < best:
                best = count
                for k in range(N):
                    closest[k] = working[k]
            if later == earlier:
                break
            direction = 1 if later else -1
        if direction > 0:
            lo = b + 1
        else:
            hi = b - 1
    return False, probes, best <= N, primal, stat, dual, step


@njit(cache=True)
def _cost(A, B, Q, S, r, x0, U):  # pragma: no cover - compiled
    """The program's objective sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T S x_N + r sum u_k^2 of the plan U, by a rollout,
    its terms summed with Neumaier's compensated summation (the terms reach ~1e17 at N = 800 beside ones ~1)."""
    N = U.shape[0]
    n = _NX
    x = x0.copy()
    xn = np.empty(n)
    total = 0.0
    comp = 0.0
    for k in range(N + 1):
        if k >= 1:
            W = Q if k < N else S
            term = 0.0
            for i in range(n):
                t = 0.0
                for j in range(n):
                    t += W[i, j] * x[j]
                term += x[i] * t
            t = total + term
            if abs(total) >= abs(term):
                comp += (total - t) + term
            else:
                comp += (term - t) + total
            total = t
        if k == N:
            break
        term = r * U[k] * U[k]
        t = total + term
        if abs(total) >= abs(term):
            comp += (total - t) + term
        else:
            comp += (term - t) + total
        total = t
        for i in range(n):
            t = B[i] * U[k]
            for j in range(n):
                t += A[i, j] * x[j]
            xn[i] = t
        for i in range(n):
            x[i] = xn[i]
    return total + comp


_COMPILED = []


def _compile() -> None:
    """Compiles (or loads from numba's on-disk cache) every kernel once per process, on a 2-step toy problem,
    so that no solve pays for it."""
    if _COMPILED:
        return
    A, B, K = np.eye(_NX), np.ones(_NX), np.zeros(_NX)
    x0 = np.zeros(_NX)
    working = np.array([1, 0], dtype=np.int8)
    U, G, bb, hh, grad, scale = np.empty(2), np.empty((2, _NX)), np.empty(2), np.empty(2), np.empty(2), np.empty(2)
    tables, F = _run_tables(A, B, K, 1.0, 2), np.zeros((2, _NX))
    _lqr_rollout(A, B, K, x0, U)
    _cost(A, B, A, A, 1.0, x0, U)
    _riccati_runs(A, B, K, A, 1.0, x0, working, 1.0, tables, F, U, G, bb, hh)
    _kkt(A, B, K, 1.0, x0, U, working, 1.0, grad, scale)
    _kkt_head(A, B, K, 1.0, x0, U, working, 1.0, grad, scale, 0)
    _column(A, B, K, 1.0, 0, 0, grad, scale)
    _certify(A, B, K, 1.0, x0, U, working, 1.0, 1e-9, 1e-7, 1e-9, grad, scale)
    _saturated(A, B, K, 1.0, x0, 1.0, 1, 1e-9, 1e-7, 1e-9, U.copy(), working.copy(), grad, scale)
    tol = (1e-9, 1e-7, 1e-9)
    _switch_search(
        A, B, K, A, 1.0, x0, 1.0, 1, -1, *tol, tables, F, U, G, bb, hh, grad, scale, working.copy(), working.copy()
    )
    history = np.empty((1, 2), dtype=np.int8)
    _active_set(A, B, K, A, 1.0, x0, working, 1.0, 1, True, *tol, tables, F, U, G, bb, hh, grad, scale, history)
    _COMPILED.append(True)


@dataclasses.dataclass(frozen=True)
class ExactMpcInfo:
    """What one :meth:`ExactMpcQp.solve` did.

    Attributes:
        iterations: working sets solved by the recursion (0 when the LQR plan was already feasible).
        primal: max constraint violation of the returned plan, N*m (held steps: distance from the limit).
        stationarity: max |dcost/du_k| on free steps, relative to the rounding scale of its terms.
        dual: max wrong-signed multiplier on held steps, same relative measure.
        step: N*m, the Newton refinement's step where the certificate needed one (0 otherwise; see ``kkt``).
        fallback: True when no certified plan was found (then U is None): a solver error, counted by the caller.
        method: "lqr" (unconstrained plan feasible), "pdas", "primal", "daqp" or "none".
        status: "certified", or why not.
    """

    iterations: int
    primal: float
    stationarity: float
    dual: float
    step: float
    fallback: bool
    method: str
    status: str


class ExactMpcQp:
    """The MPC QP with the DARE terminal cost, solved exactly and certified at every state.

    Built once from plain arrays (or :meth:`from_program`); holds only constants. Use::

        qp = ExactMpcQp(Ad=Ad, Bd=Bd, Q=Q, R=R, K=K, S=S, torque_limit=3.0, horizon=200)
        U, working, info = qp.solve(x0, warm=working)  # warm: the previous step's working set, or None
        u0 = U[0] if not info.fallback else saturated_lqr(x0)  # the caller counts info.fallback

    ``working`` (N,) int8 is the caller's to keep between steps (e.g. in the Drake Context).
    """

    def __init__(
        self,
        *,
        Ad: np.ndarray,
        Bd: np.ndarray,
        Q: np.ndarray,
        R: np.ndarray,
        K: np.ndarray,
        S: np.ndarray,
        torque_limit: float,
        horizon: int,
        max_pdas_iterations: int = 6,
        max_run_iterations: int | None = None,
        tol_primal: float = 1e-9,
        tol_stationarity: float = 1e-7,
        tol_dual: float = 1e-12,
    ):
        """
        Args:
            Ad (4, 4), Bd (4, 1): the discrete model (public order). Q (4, 4), R (1, 1): the weights, R in
                1/(N*m)^2. K (1, 4): the DLQR gain (u = -K x). S (4, 4): the DARE solution, the terminal weight.
            torque_limit: |u| bound, N*m (> 0; inf for none).
            horizon: N >= 1 steps.
            max_pdas_iterations: primal-dual iterations (stage 2 of the module docstring).
            max_run_iterations: one-per-run iterations in all (stage 5, default 2 N + 10) before DAQP (stage 6).
            tol_primal: |u| may exceed the limit by this fraction of it (1e-9: far below 1e-6 N*m).
            tol_stationarity, tol_dual: relative to the rounding scale of the gradient's terms (see ``_kkt``).
        """
        if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
            raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
        if not torque_limit > 0:
            raise ValueError(f"torque_limit must be > 0 N*m, got {torque_limit!r}")
        self.A = np.ascontiguousarray(Ad, dtype=float)
        self.B = np.ascontiguousarray(np.asarray(Bd, dtype=float).reshape(-1))
        self.K = np.ascontiguousarray(np.asarray(K, dtype=float).reshape(-1))
        self.Q = np.asarray(Q, dtype=float)
        self.S = np.asarray(S, dtype=float)
        self._Qc, self._Sc = np.ascontiguousarray(self.Q), np.ascontiguousarray(self.S)
        self.r = float(np.asarray(R, dtype=float).reshape(-1)[0])
        n = self.A.shape[0]
        if n != _NX or self.A.shape != (n, n) or self.B.shape != (n,) or self.K.shape != (n,):
            raise ValueError(f"Ad must be ({_NX}, {_NX}), Bd ({_NX}, 1) and K (1, {_NX})")
        self.Ac = np.ascontiguousarray(self.A - np.outer(self.B, self.K))
        self.weight = self.r + float(self.B @ self.S @ self.B)  # R + Bd^T S Bd, 1/(N*m)^2
        self.limit = float(torque_limit)
        self.horizon = N = int(horizon)
        self._check_dare()
        # F[k] = -K Ac^k: the LQR plan is F x0.
        F = np.empty((N, n))
        row = -self.K.copy()
        for k in range(N):
            F[k] = row
            row = row @ self.Ac
        self.F = F
        self._tables = _run_tables(self.A, self.B, self.K, self.weight, N)
        # The last step of a plan saturated at s * limit: x_{N-1} = A^{N-1} x0 + s limit sum_{j<N-1} A^j B. Its
        # multiplier has the right sign only if the LQR input there, -K x_{N-1}, is beyond s * limit too: a
        # necessary condition, checked in O(1) before the saturated plans' certificates.
        power, total = np.eye(n), np.zeros(n)
        for _ in range(N - 1):
            total = total + power @ self.B
            power = self.A @ power
        self._last_row = -self.K @ power  # -K A^{N-1} (4,)
        self._last_gain = float(-self.K @ total)  # -K sum A^j B, 1
        self.max_pdas_iterations = int(max_pdas_iterations)
        self.max_run_iterations = 2 * N + 10 if max_run_iterations is None else int(max_run_iterations)
        self.max_short_run_iterations = 10  # stage 5a, before the switch search
        self.tol_p = tol_primal * max(1.0, self.limit) if np.isfinite(self.limit) else np.inf
        self.tol_s = float(tol_stationarity)
        self.tol_d = float(tol_dual)
        self._L = None  # the condensed map v -> u - F x0, built on first use by DAQP
        _compile()

    def _check_dare(self) -> None:
        """The pre-stabilised cost identity needs S to solve the DARE with K its gain (1e-8 relative)."""
        A, B, Q, S, K, r = self.A, self.B, self.Q, self.S, self.K, self.r
        gain = (B @ S @ A) / (r + B @ S @ B)
        if np.abs(gain - K).max() > 1e-8 * max(1.0, np.abs(K).max()):
            raise ValueError("K is not the DLQR gain of (Ad, Bd, R, S)")
        residual = A.T @ S @ A - S + Q - np.outer(A.T @ S @ B, gain)
        if np.abs(residual).max() > 1e-8 * max(1.0, np.abs(S).max()):
            raise ValueError("S does not solve the DARE of (Ad, Bd, Q, R)")

    @classmethod
    def from_program(cls, problem, **kwargs) -> ExactMpcQp:
        """Built from the arrays in an :class:`~acrobot_drake.qp.MpcProblem`'s MathematicalProgram."""
        data = qp_arrays_from_program(problem)
        return cls(**data, **kwargs)

    # -- the solve ---------------------------------------------------------------------------------------------

    def cost(self, x0: np.ndarray, U: np.ndarray) -> float:
        """The program's objective of the plan U (N,) from x0 (4,), by a rollout with compensated summation."""
        return float(
            _cost(self.A, self.B, self._Qc, self._Sc, self.r, np.ascontiguousarray(x0, float), np.ascontiguousarray(U))
        )

    def lqr_plan(self, x0: np.ndarray) -> np.ndarray:
        """The unconstrained optimum -K Ac^k x0 (N,), N*m."""
        return self.F @ np.asarray(x0, dtype=float)

    def kkt(self, x0: np.ndarray, U: np.ndarray, working: np.ndarray) -> tuple[float, float, float, float]:
        """The full QP's KKT residuals of a plan and its working set, computed independently of the recursion.

        Returns:
            (primal N*m, stationarity (relative), dual (relative), step N*m); see ``_kkt``. Where the plain
            stationarity test fails on a few free steps, a Newton refinement decides: far from upright a free
            step can sit before hundreds of held ones, and there the cost's curvature in it reaches ~1e41, so
            the rounding of u itself (1e-16 N*m) already leaves a gradient ~1e26 that no relative test of the
            gradient passes. The refinement takes those steps' columns of the Hessian (by the same adjoint,
            from a unit input and x0 = 0), solves for the Newton step d on them, and re-tests the refined
            gradient (stationarity on every free step, multiplier signs on held ones) at U + d; ``step`` = max
            |d|, which :meth:`certified` bounds by 1e-9 * limit: the plan is then within that of a KKT point.
        """
        N = self.horizon
        x0 = np.asarray(x0, float)
        grad, scale = np.empty(N), np.empty(N)
        U = np.ascontiguousarray(U, dtype=float)
        working = np.ascontiguousarray(working, dtype=np.int8)
        return _certify(
            self.A,
            self.B,
            self.K,
            self.weight,
            x0,
            U,
            working,
            self.limit,
            self.tol_p,
            self.tol_s,
            self.tol_d,
            grad,
            scale,
        )

    def certified(self, residuals: tuple[float, float, float, float]) -> bool:
        """Whether KKT residuals (from :meth:`kkt`) certify the plan as the QP's optimum."""
        primal, stat, dual, step = residuals
        return primal <= self.tol_p and stat <= self.tol_s and dual <= self.tol_d and step <= self.tol_p

    def plan_for(self, x0: np.ndarray, working: np.ndarray) -> np.ndarray:
        """The exact minimiser with the working set's steps held (the recursion alone, not certified)."""
        N = self.horizon
        U, G, bb, hh = np.empty(N), np.empty((N, _NX)), np.empty(N), np.empty(N)
        w = np.ascontiguousarray(working, dtype=np.int8)
        x0 = np.ascontiguousarray(x0, dtype=float)
        _riccati_runs(
            self.A, self.B, self.K, self.Ac, self.weight, x0, w, self.limit, self._tables, self.F, U, G, bb, hh
        )
        return U

    def solve(self, x0: np.ndarray, warm: np.ndarray | None = None):
        """The exact MPC plan from the public state x0 (4,).

        Args:
            warm: the working set (N,) int8 that the previous control step returned, or None (cold). It is
                shifted by one step here.

        Returns:
            (U, working, info): the certified optimum U (N,) in N*m (None if ``info.fallback``), its working set
            (N,) int8 (steps held at -limit / free / +limit; zeros on a fallback), and an :class:`ExactMpcInfo`.
        """
        x0 = np.ascontiguousarray(x0, dtype=float)
        N = self.horizon
        if x0.shape != (_NX,):
            raise ValueError(f"x0 must have shape ({_NX},), got {x0.shape}")
        if warm is not None:
            warm = np.asarray(warm)
            if warm.shape != (N,) or not np.all(np.isin(warm, (-1, 0, 1))):
                raise ValueError(f"warm must be an int8 array of shape ({N},) in {{-1, 0, 1}}")
        f = self.F @ x0
        zeros = np.zeros(N, dtype=np.int8)
        if not np.all(np.isfinite(f)):
            return None, zeros, ExactMpcInfo(0, np.inf, np.inf, np.inf, np.inf, True, "none", "non-finite state")
        if np.abs(f).max() <= self.limit + self.tol_p:
            U_lqr = np.empty(N)
            _lqr_rollout(self.A, self.B, self.K, x0, U_lqr)
            res = self.kkt(x0, U_lqr, zeros)
            if self.certified(res):
                return U_lqr, zeros, ExactMpcInfo(0, *res, False, "lqr", "certified")
        found_any = [False]
        chosen = None
        for U, working, info in self._stages(x0, warm, f, found_any):
            if info.fallback:
                if chosen is None:
                    return U, working, info
                break
            if info.dual == 0.0 and chosen is None:
                return U, working, info  # a certificate with no wrong-signed multiplier at all: decisive
            cost = self.cost(x0, U)
            iterations = info.iterations
            if chosen is None or cost < chosen[3]:
                chosen = (U, working, info, cost)
            found_any[0] = True
            if info.dual == 0.0:
                break
        U, working, info, _ = chosen
        return U, working, dataclasses.replace(info, iterations=iterations, status="certified, lowest cost of several")

    def _stages(self, x0, warm, f, found_any):
        """Stages 2-7 of the module docstring as a generator of (U, working, info): every certified plan in turn,
        then (only if none was) the expensive stages, and a fallback info last if none certified. After a
        certified plan the cheap stages (saturated, primal-dual, one-per-run, switch search) go on, so that
        :meth:`solve` can compare it with theirs (see "Marginal certificates" in the module docstring)."""
        N = self.horizon
        zeros = np.zeros(N, dtype=np.int8)
        start = np.zeros(N, dtype=np.int8)
        if warm is not None and np.any(warm[1:] != 0):
            start[: N - 1] = warm[1:].astype(np.int8)
        else:
            start[f > self.limit] = 1
            start[f < -self.limit] = -1
        U = np.empty(N)
        G, bb, hh = np.empty((N, _NX)), np.empty(N), np.empty(N)
        grad, scale = np.empty(N), np.empty(N)
        history = np.empty((max(self.max_pdas_iterations, self.max_run_iterations), N), dtype=np.int8)
        iterations, why = 0, []

        def run(working, cap, one_per_run):
            status, its, primal, stat, dual, step = _active_set(
                self.A,
                self.B,
                self.K,
                self.Ac,
                self.weight,
                x0,
                working,
                self.limit,
                cap,
                one_per_run,
                self.tol_p,
                self.tol_s,
                self.tol_d,
                self._tables,
                self.F,
                U,
                G,
                bb,
                hh,
                grad,
                scale,
                history,
            )
            return status, its, (primal, stat, dual, step)

        # Stage 3 (first when cold or the warm start is saturated: two certificates, no recursion): the whole
        # horizon at one bound.
        warm_used = warm is not None and np.any(warm[1:] != 0)
        saturated_first = warm is None or not np.any(start[: N - 1] == 0)

        def saturated_stage():
            nonlocal iterations
            last = float(self._last_row @ x0)
            margin = 1e-6 * self.limit
            if (
                last + self.limit * self._last_gain >= self.limit - margin
                or last - self.limit * self._last_gain <= -self.limit + margin
            ):
                U_sat, W_sat = np.empty(N), np.empty(N, dtype=np.int8)
                sign, *res = _saturated(
                    self.A,
                    self.B,
                    self.K,
                    self.weight,
                    x0,
                    self.limit,
                    1 if f[0] > 0 else -1,
                    self.tol_p,
                    self.tol_s,
                    self.tol_d,
                    U_sat,
                    W_sat,
                    grad,
                    scale,
                )
                iterations += 1 if sign == (1 if f[0] > 0 else -1) else 2
                if sign != 0:
                    yield U_sat.copy(), W_sat.copy(), ExactMpcInfo(iterations, *res, False, "saturated", "certified")

        if saturated_first:
            yield from saturated_stage()
        # Stage 2: primal-dual iterations.
        working = start.copy()
        status, its, res = run(working, self.max_pdas_iterations, False)
        iterations += its
        if status == _CERTIFIED:
            yield U.copy(), working.copy(), ExactMpcInfo(iterations, *res, False, "pdas", "certified")
        else:
            why.append(f"pdas: {_STATUS_TEXT[status]}")
        if warm_used and not found_any[0]:
            # Stage 2b: the warm start did not certify (a push, or a warm start from an unrelated state): the cold
            # start's stages, before going on from the warm one. Measured at N = 800 along sequences of unrelated
            # states: without them the warm path reached DAQP (34-65 ms) where the cold one answered in < 0.6 ms.
            cold = np.zeros(N, dtype=np.int8)
            cold[f > self.limit] = 1
            cold[f < -self.limit] = -1
            if not saturated_first:
                yield from saturated_stage()
            if not found_any[0]:
                working = cold.copy()
                status_cold, its, res = run(working, self.max_pdas_iterations, False)
                iterations += its
                if status_cold == _CERTIFIED:
                    yield U.copy(), working.copy(), ExactMpcInfo(iterations, *res, False, "cold pdas", "certified")
            if not found_any[0]:
                working = cold.copy()
                status_cold, its, res = run(working, min(self.max_short_run_iterations, self.max_run_iterations), True)
                iterations += its
                if status_cold == _CERTIFIED:
                    yield (
                        U.copy(),
                        working.copy(),
                        ExactMpcInfo(iterations, *res, False, "cold one-per-run", "certified"),
                    )
        # Stage 5a: a few one-per-run iterations (they finish most plans that are no single switch).
        working = start.copy()
        short = min(self.max_short_run_iterations, self.max_run_iterations)
        status, its, res = run(working, short, True)
        iterations += its
        if status == _CERTIFIED:
            yield U.copy(), working.copy(), ExactMpcInfo(iterations, *res, False, "one-per-run", "certified")
        # Stage 4: one switch.
        first = 1 if f[0] > 0 else -1
        families = [(first, 0), (first, -first), (-first, first)]
        if np.any(start == -first):  # the start already switches: that family first
            families[0], families[1] = families[1], families[0]
        nearest, second_run = [], []
        for sign, tail in families:
            found, its, closest = self._switch_search(x0, sign, tail)
            iterations += its
            if found is not None:
                U_found, working_found, res = found
                yield U_found, working_found, ExactMpcInfo(iterations, *res, False, "switch", "certified")
                continue
            if closest is not None:
                nearest.append(closest)
                if tail != 0:
                    second_run.append(closest)
        why.append("switch: none certified")
        # Stage 4b: primal-dual iterations from the closest probes (a switch found, the rest of W off by a few).
        for closest in nearest:
            working_near = closest.copy()
            status_near, its, res = run(working_near, self.max_pdas_iterations, False)
            iterations += its
            if status_near == _CERTIFIED:
                yield U.copy(), working_near.copy(), ExactMpcInfo(iterations, *res, False, "switch+pdas", "certified")
        # Stage 4c: a switch, then a run at the other bound that ends before the horizon (a free tail): bisection
        # over the run's end from the closest probes of the switch families.
        if not found_any[0]:
            for closest in second_run:
                found, its = self._run_end_search(x0, closest)
                iterations += its
                if found is not None:
                    yield *found[:2], ExactMpcInfo(iterations, *found[2], False, "switch+run end", "certified")
                    if found_any[0]:
                        continue
                    break
        if found_any[0]:
            return  # the expensive stages below only when nothing has been certified
        # Stage 5b: the rest of the one-per-run iterations, from where 5a stopped.
        if status != _CYCLE:
            status, its, res = run(working, self.max_run_iterations - short, True)
            iterations += its
            if status == _CERTIFIED:
                yield U.copy(), working.copy(), ExactMpcInfo(iterations, *res, False, "one-per-run", "certified")
                return
        why.append(f"one-per-run: {_STATUS_TEXT[status]}")
        primal, stat, dual = res[:3]
        working = self._daqp_working_set(x0, f)
        iterations += 1
        if working is not None:
            U = self.plan_for(x0, working)
            res = self.kkt(x0, U, working)
            if self.certified(res):
                yield U, working, ExactMpcInfo(iterations, *res, False, "daqp", "certified")
                return
            primal, stat, dual, step = res
            why.append(
                f"daqp: not certified (primal {primal:.2g}, stationarity {stat:.2g}, dual {dual:.2g}, step {step:.2g})"
            )
        else:
            why.append("daqp: failed")
        yield None, zeros, ExactMpcInfo(iterations, primal, stat, dual, np.inf, True, "none", "; ".join(why))

    def _switch_search(self, x0: np.ndarray, first: int, tail: int):
        """Search over one switch: W_b holds steps < b at ``first`` * limit, frees step b, and holds the rest at
        ``tail`` * limit (tail = -first: the shape of the optimal plans of most states the linear MPC cannot
        bring back) or frees them (tail = 0: a saturated start, then the approach).

        One-per-run iterations move such a switch by one step every two iterations (hundreds of iterations when
        a warm start's switch is far off); here each probe says which way it must move: the free step beyond the
        first run's bound -> later, beyond the second's -> earlier (then the plan with that step held is tried
        too: a switch with no free step); within the bounds, a wrong multiplier in the second run -> later, in the
        first -> earlier. Bisection over b (compiled: :func:`_switch_search`). Nothing
        guarantees that signal is monotone in b: a probe that points both ways ends the search, and only a
        certified probe is returned.

        Returns:
            ((U, working, residuals) or None, probes, the working set of the probe with the fewest wrong
            multipliers among those whose free step was within the limit, or None): the start of the
            primal-dual iterations that follow a failed search.
        """
        N = self.horizon
        U, G, bb, hh = np.empty(N), np.empty((N, _NX)), np.empty(N), np.empty(N)
        grad, scale = np.empty(N), np.empty(N)
        working, closest = np.empty(N, dtype=np.int8), np.empty(N, dtype=np.int8)
        found, probes, has_closest, *res = _switch_search(
            self.A,
            self.B,
            self.K,
            self.Ac,
            self.weight,
            x0,
            self.limit,
            int(first),
            int(tail),
            self.tol_p,
            self.tol_s,
            self.tol_d,
            self._tables,
            self.F,
            U,
            G,
            bb,
            hh,
            grad,
            scale,
            working,
            closest,
        )
        return ((U, working, tuple(res)) if found else None), probes, (closest if has_closest else None)

    def _run_end_search(self, x0: np.ndarray, closest: np.ndarray):
        """Bisection over the end e of the second run of a switch probe: W holds steps < b at one bound, frees b,
        holds b < k < e at the other bound and frees k >= e (the LQR tail). Optima of this shape (measured: N = 800,
        3 N*m, a box x1 state, and N = 400, 1 N*m) have no one-switch family, and the one-per-run stage needed
        226-308 working sets for them. The first free tail step beyond the run's bound -> e later; a wrong
        multiplier inside the run -> e earlier; anything else ends the search. Only a certified probe is returned.

        Returns:
            ((U, working, residuals) or None, probes).
        """
        N = self.horizon
        free = np.flatnonzero(closest == 0)
        if free.size == 0 or free[0] + 1 >= N or closest[free[0] + 1] == 0:
            return None, 0
        b = int(free[0])
        second = int(closest[b + 1])
        U, G, bb, hh = np.empty(N), np.empty((N, _NX)), np.empty(N), np.empty(N)
        grad, scale = np.empty(N), np.empty(N)
        working = np.empty(N, dtype=np.int8)
        lo, hi, probes = b + 2, N - 1, 0
        while lo <= hi:
            e = (lo + hi) // 2
            working[:b] = closest[:b]
            working[b] = 0
            working[b + 1 : e] = second
            working[e:] = 0
            _riccati_runs(
                self.A,
                self.B,
                self.K,
                self.Ac,
                self.weight,
                x0,
                working,
                self.limit,
                self._tables,
                self.F,
                U,
                G,
                bb,
                hh,
            )
            res = _certify(
                self.A,
                self.B,
                self.K,
                self.weight,
                x0,
                U,
                working,
                self.limit,
                self.tol_p,
                self.tol_s,
                self.tol_d,
                grad,
                scale,
            )
            probes += 1
            if self.certified(res):
                return (U, working.copy(), res), probes
            if second * U[e] > self.limit + self.tol_p:
                lo = e + 1
            elif np.any(working[b + 1 : e] * grad[b + 1 : e] > self.tol_d * scale[b + 1 : e]):
                hi = e - 1
            else:
                break
        return None, probes

    def condensed(self) -> tuple[np.ndarray, np.ndarray]:
        """The condensed pre-stabilised QP's data: (L (N, N), F (N, 4)) with u = F x0 + L v.

        The QP is min (R + Bd^T S Bd) |v|^2 s.t. -limit <= F x0 + L v <= limit (for DAQP and the peers).
        """
        if self._L is None:
            N = self.horizon
            h = np.empty(N)  # h[m] = -K Ac^m B: u_{j+1+m}'s response to v_j
            x = self.B.copy()
            for m in range(N):
                h[m] = -self.K @ x
                x = self.Ac @ x
            L = np.eye(N)
            for k in range(1, N):
                L[k, :k] = h[k - 1 :: -1]
            self._L = L
        return self._L, self.F

    def _daqp_working_set(self, x0: np.ndarray, f: np.ndarray) -> np.ndarray | None:
        """DAQP's active set on the condensed pre-stabilised QP, as a working set (None if DAQP failed)."""
        import daqp

        L, _ = self.condensed()
        N = self.horizon
        H = 2.0 * self.weight * np.eye(N)
        v, _, flag, info = daqp.solve(H, np.zeros(N), L, self.limit - f, -self.limit - f)
        if flag != 1:
            return None
        lam = np.asarray(info["lam"])
        return np.where(lam > 0, 1, np.where(lam < 0, -1, 0)).astype(np.int8)


def qp_arrays_from_program(problem) -> dict:
    """(Ad, Bd, Q, R, K, S, torque_limit, horizon) read from an MpcProblem's MathematicalProgram.

    Reads its bindings: the dynamics x_{k+1} - Ad x_k - Bd u_k = 0 (linear equalities), the stage, terminal and
    input costs (quadratic costs, 1/2 z^T (2 W) z) and the input bounds (a bounding box). K is the DLQR gain
    computed from the terminal weight S, which the constructor checks against the DARE.
    """
    prog = problem._prog
    u = list(problem._u)
    x = problem._x  # (N, n): x_1 .. x_N
    N, n = x.shape
    index = {var.get_id(): i for i, var in enumerate(prog.decision_variables())}
    u_ids = [index[v.get_id()] for v in u]
    x_ids = [[index[v.get_id()] for v in row] for row in x]
    Ad = Bd = None
    for binding in prog.linear_equality_constraints():
        ids = [index[v.get_id()] for v in binding.variables()]
        M = binding.evaluator().GetDenseA()
        if len(ids) == 2 * n + 1 and ids[:n] == x_ids[1] and ids[n : 2 * n] == x_ids[0]:
            Ad, Bd = -M[:, n : 2 * n], -M[:, 2 * n :]
        elif len(ids) == n + 1 and ids[:n] == x_ids[0] and Bd is None:
            Bd = -M[:, n:]
    if Ad is None:
        raise ValueError("the program has no dynamics constraint between x_1 and x_2 (horizon < 2?)")
    Q = S = R = None
    for binding in prog.quadratic_costs():
        ids = [index[v.get_id()] for v in binding.variables()]
        W = 0.5 * binding.evaluator().Q()
        if ids == x_ids[0]:
            Q = W
        elif ids == x_ids[N - 1]:
            S = W
        elif ids == u_ids:
            R = W[:1, :1]
    limit = np.inf
    for binding in prog.bounding_box_constraints():
        ids = [index[v.get_id()] for v in binding.variables()]
        if ids == u_ids:
            limit = float(binding.evaluator().upper_bound()[0])
    r = float(R[0, 0])
    K = ((Bd.T @ S @ Ad) / (r + float(Bd[:, 0] @ S @ Bd[:, 0]))).reshape(1, -1)
    return {"Ad": Ad, "Bd": Bd, "Q": Q, "R": R, "K": K, "S": S, "torque_limit": limit, "horizon": int(N)}
