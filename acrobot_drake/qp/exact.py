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
free inputs solves it exactly in O(N) with 4x4 algebra, in the pre-stabilised variables v_k = u_k + K x_k
(whose cost is x_0^T S x_0 + (R + Bd^T S Bd) sum v_k^2, so the recursion starts from zero after the last held step
and the tail of the plan is exactly the LQR's). No dense factorisation is formed, so nothing squares cond(L_W)
(Drake's equality-constrained QP solver, used by :class:`~acrobot_drake.qp.ActiveSetMpcProblem`, does).

**Which working set.** In order, each stage's plan returned only if the certificate below passes:

1. The LQR plan F x0, if it respects the limit (W empty; 84% of closed-loop steps): one matrix-vector product.
2. Primal-dual active-set iterations (violated free steps join W, held steps whose multiplier has the wrong sign
   leave, all at once; at most 6), from the caller's previous W shifted by one step (warm) or from the steps where
   the LQR plan breaks the limit (cold). Usually 1-3 iterations near upright; they cycle on long saturated plans.
3. The whole horizon at +limit, then at -limit (fallen and spinning states).
4. A search over one switch (:meth:`ExactMpcQp._switch_search`): a run at one bound, one free step, then free
   steps or a run at the other bound, bisected on the switching step (the shape of most unrecoverable plans).
5. "One-per-run" iterations from the same start as 2: violated free steps join, and in each run of steps held at
   one bound only the step with the largest wrong multiplier leaves (slower, never cycled on a state tried).
6. DAQP (a dual active-set QP solver in C) on the condensed pre-stabilised QP proposes a W, polished by the
   recursion.

Only if all fail does :meth:`ExactMpcQp.solve` return ``U = None`` with ``info.fallback = True``: a plan is never
returned unless it passed the certificate. (Bertsekas' projected Newton method with this recursion was tried
for stage 5 and dropped: 50-800 iterations on these states, its clipped Newton steps being tiny.)

**The certificate (every answer).** Independently of the recursion, the returned plan U is rolled out through the
dynamics, v_k = u_k + K x_k, and the gradient of the full QP's cost w.r.t. every u_j is computed by an adjoint
pass; then: every |u_k| <= limit (primal, 1e-9 relative), the gradient vanishes on the free steps
(stationarity, relative to the rounding scale of its own terms) and has the sign of a valid multiplier on the held
steps (dual feasibility). Those are the KKT conditions of the convex QP, so a certified plan is its unique optimum
(up to the tolerances). Where a free step precedes a long held run, the cost's curvature in that step is huge
(~1e41 at N = 800) and rounding of u alone breaks the relative stationarity test; then a Newton refinement on
those few steps decides (:meth:`ExactMpcQp.kkt`).

**Why this and not DAQP alone.** DAQP is the well-kept library that fits this QP best (and it is kept as the last
proposer and as a benchmark peer): its proposed active sets were right on every state tried. But it adds one
constraint per iteration, 200-400 iterations on long saturated plans, 5-14 ms per solve here at N = 200; the O(N)
recursion inside the stages above is both the exact polish and ~10x faster. The loops are compiled with numba (a
well-kept JIT compiler for numpy code): in plain Python one 4x4 recursion over N = 200 costs ~1 ms.

**Known limits (measured).** At N = 800 a few far states still end in a fallback (flagged, no plan): 2 of 30
box x20 states at 1 N*m and 3 of 30 fallen states at 10 N*m (none of 30 per set at N = 25, or at N = 800 in
the other sets tried), each after 0.3-0.5 s in the DAQP stage; the reference solve fails on such states too (the
predicted state grows by ~1e21 over a saturated horizon of 800 steps). At N = 800 a solve takes up to ~3 ms CPU
in the saturated regimes (the recursion is O(N)), except where the DAQP stage is reached (59 ms for one box x1
state at 3 N*m, certified). Where the reference's own polish succeeded on
stiff plans (a free step before a long held run), it and this solver have the same W, and the reference's plan
has the larger KKT residual (1e-9 relative against 1e-16); they then differ by up to ~3e-6 N*m over the plan
(1.3e-7 N*m in u_0 on the 2.5 N*m closed loop).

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

_STATUS_TEXT = {
    _MAX_ITER: "iteration cap",
    _CYCLE: "working set repeated",
    _INEXACT: "recursion inexact (stationarity not met)",
}


@njit(cache=True)
def _riccati(A, B, K, Ac, w, x0, working, limit, top, Ps, ps, U, G, bb, hh):  # pragma: no cover - compiled
    """The plan U (N,) with the held inputs at +-limit and the free ones optimal.

    Backward: the cost-to-go from step k, over v_k .. v_{N-1}, is x^T P_k x + 2 p_k^T x + const, kept in
    Ps (N + 1, 4, 4) and ps (N + 1, 4); P = p = 0 after the last held step (there v = 0). A held step (u = c) has
    v = c + K x and x+ = A x + B c; a free one chooses v with x+ = Ac x + B v. Only steps ``top`` .. 0 are
    recomputed: the caller guarantees that W is unchanged beyond ``top`` since Ps[top + 1], ps[top + 1] were
    computed (``top = N - 1`` recomputes all). Forward: the free v_k = -(G_k x_k + bb_k) / hh_k, u_k = v_k - K x_k.
    """
    N = working.shape[0]
    n = _NX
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
    Ps,
    ps,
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
        (status, iterations, primal, stationarity, dual): status 1 when U is certified.
    """
    N = working.shape[0]
    primal = np.inf
    stat = np.inf
    dual = np.inf
    for it in range(max_iter):
        for h in range(it):
            same = True
            for k in range(N):
                if history[h, k] != working[k]:
                    same = False
                    break
            if same:
                return _CYCLE, it, primal, stat, dual
        top = N - 1
        if it > 0:
            top = -1
            for k in range(N - 1, -1, -1):
                if history[it - 1, k] != working[k]:
                    top = k
                    break
        for k in range(N):
            history[it, k] = working[k]
        _riccati(A, B, K, Ac, w, x0, working, limit, top, Ps, ps, U, G, bb, hh)
        primal, stat, dual = _kkt(A, B, K, w, x0, U, working, limit, grad, scale)
        if primal <= tol_p and stat <= tol_s and dual <= tol_d:
            return _CERTIFIED, it + 1, primal, stat, dual
        if stat > tol_s:
            return _INEXACT, it + 1, primal, stat, dual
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
    return _MAX_ITER, max_iter, primal, stat, dual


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
    Ps, ps = np.zeros((3, _NX, _NX)), np.zeros((3, _NX))
    _riccati(A, B, K, A, 1.0, x0, working, 1.0, 1, Ps, ps, U, G, bb, hh)
    _kkt(A, B, K, 1.0, x0, U, working, 1.0, grad, scale)
    history = np.empty((1, 2), dtype=np.int8)
    _active_set(
        A, B, K, A, 1.0, x0, working, 1.0, 1, True, 1e-9, 1e-7, 1e-9, Ps, ps, U, G, bb, hh, grad, scale, history
    )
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
        tol_dual: float = 1e-9,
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
        primal, stat, dual = _kkt(self.A, self.B, self.K, self.weight, x0, U, working, self.limit, grad, scale)
        if stat <= self.tol_s or primal > self.tol_p:
            return primal, stat, dual, 0.0
        free = working == 0
        stiff = np.flatnonzero(free & (np.abs(grad) > self.tol_s * scale))
        if stiff.size > 8:
            return primal, stat, dual, np.inf
        zeros_x, zeros_w = np.zeros(_NX), np.zeros(N, dtype=np.int8)
        columns = np.empty((stiff.size, N))
        col_scale = np.empty(N)
        for i, j in enumerate(stiff):
            unit = np.zeros(N)
            unit[j] = 1.0
            _kkt(self.A, self.B, self.K, self.weight, zeros_x, unit, zeros_w, np.inf, columns[i], col_scale)
        d = np.linalg.solve(columns[:, stiff].T, -grad[stiff])
        refined = grad + d @ columns
        refined_scale = scale + np.abs(d) @ np.abs(columns)
        moved = U[stiff] + d
        primal = max(primal, float(np.max(np.abs(moved) - self.limit, initial=0.0)))
        ratio = refined / refined_scale
        stat = float(np.max(np.abs(ratio[free]), initial=0.0))
        dual = float(np.max(working[~free] * ratio[~free], initial=0.0))
        return primal, stat, max(dual, 0.0), float(np.abs(d).max())

    def certified(self, residuals: tuple[float, float, float, float]) -> bool:
        """Whether KKT residuals (from :meth:`kkt`) certify the plan as the QP's optimum."""
        primal, stat, dual, step = residuals
        return primal <= self.tol_p and stat <= self.tol_s and dual <= self.tol_d and step <= self.tol_p

    def plan_for(self, x0: np.ndarray, working: np.ndarray) -> np.ndarray:
        """The exact minimiser with the working set's steps held (the recursion alone, not certified)."""
        N = self.horizon
        U, G, bb, hh = np.empty(N), np.empty((N, _NX)), np.empty(N), np.empty(N)
        Ps, ps = np.zeros((N + 1, _NX, _NX)), np.zeros((N + 1, _NX))
        w = np.ascontiguousarray(working, dtype=np.int8)
        x0 = np.asarray(x0, float)
        _riccati(self.A, self.B, self.K, self.Ac, self.weight, x0, w, self.limit, N - 1, Ps, ps, U, G, bb, hh)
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
            res = self.kkt(x0, f, zeros)
            if self.certified(res):
                return f, zeros, ExactMpcInfo(0, *res, False, "lqr", "certified")
        start = np.zeros(N, dtype=np.int8)
        if warm is not None and np.any(warm[1:] != 0):
            start[: N - 1] = warm[1:].astype(np.int8)
        else:
            start[f > self.limit] = 1
            start[f < -self.limit] = -1
        U = np.empty(N)
        G, bb, hh = np.empty((N, _NX)), np.empty(N), np.empty(N)
        Ps, ps = np.zeros((N + 1, _NX, _NX)), np.zeros((N + 1, _NX))
        grad, scale = np.empty(N), np.empty(N)
        history = np.empty((max(self.max_pdas_iterations, self.max_run_iterations), N), dtype=np.int8)
        iterations, why = 0, []

        def run(working, cap, one_per_run):
            status, its, primal, stat, dual = _active_set(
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
                Ps,
                ps,
                U,
                G,
                bb,
                hh,
                grad,
                scale,
                history,
            )
            res = (primal, stat, dual, 0.0)
            if status == _INEXACT:
                res = self.kkt(x0, U, working)
                if self.certified(res):
                    status = _CERTIFIED
            return status, its, res

        # Stage 2: primal-dual iterations.
        working = start.copy()
        status, its, res = run(working, self.max_pdas_iterations, False)
        iterations += its
        if status == _CERTIFIED:
            return U, working, ExactMpcInfo(iterations, *res, False, "pdas", "certified")
        why.append(f"pdas: {_STATUS_TEXT[status]}")
        # Stage 3: the whole horizon at one bound.
        for sign in (1, -1):
            working = np.full(N, sign, dtype=np.int8)
            res = self.kkt(x0, np.full(N, sign * self.limit), working)
            iterations += 1
            if self.certified(res):
                return (
                    np.full(N, sign * self.limit),
                    working,
                    ExactMpcInfo(iterations, *res, False, "saturated", "certified"),
                )
        # Stage 5a: a few one-per-run iterations (they finish most plans that are no single switch).
        working = start.copy()
        short = min(self.max_short_run_iterations, self.max_run_iterations)
        status, its, res = run(working, short, True)
        iterations += its
        if status == _CERTIFIED:
            return U, working, ExactMpcInfo(iterations, *res, False, "one-per-run", "certified")
        # Stage 4: one switch.
        first = 1 if f[0] > 0 else -1
        families = [(first, 0), (first, -first), (-first, first)]
        if np.any(start == -first):  # the start already switches: that family first
            families[0], families[1] = families[1], families[0]
        for sign, tail in families:
            found, its = self._switch_search(x0, sign, tail)
            iterations += its
            if found is not None:
                U_found, working_found, res = found
                return U_found, working_found, ExactMpcInfo(iterations, *res, False, "switch", "certified")
        why.append("switch: none certified")
        # Stage 5b: the rest of the one-per-run iterations, from where 5a stopped.
        if status != _CYCLE:
            status, its, res = run(working, self.max_run_iterations - short, True)
            iterations += its
            if status == _CERTIFIED:
                return U, working, ExactMpcInfo(iterations, *res, False, "one-per-run", "certified")
        why.append(f"one-per-run: {_STATUS_TEXT[status]}")
        primal, stat, dual = res[:3]
        working = self._daqp_working_set(x0, f)
        iterations += 1
        if working is not None:
            U = self.plan_for(x0, working)
            res = self.kkt(x0, U, working)
            if self.certified(res):
                return U, working, ExactMpcInfo(iterations, *res, False, "daqp", "certified")
            primal, stat, dual, step = res
            why.append(
                f"daqp: not certified (primal {primal:.2g}, stationarity {stat:.2g}, dual {dual:.2g}, step {step:.2g})"
            )
        else:
            why.append("daqp: failed")
        return None, zeros, ExactMpcInfo(iterations, primal, stat, dual, np.inf, True, "none", "; ".join(why))

    def _switch_search(self, x0: np.ndarray, first: int, tail: int, guess: int | None = None):
        """Search over one switch: W_b holds steps < b at ``first`` * limit, frees step b, and holds the rest at
        ``tail`` * limit (tail = -first: the shape of the optimal plans of most states the linear MPC cannot
        bring back) or frees them (tail = 0: a saturated start, then the approach).

        One-per-run iterations move such a switch by one step every two iterations (hundreds of iterations when
        a warm start's switch is far off); here each probe says which way it must move: the free step beyond the
        first run's bound -> later, beyond the second's -> earlier (then the plan with that step held is tried
        too: a switch with no free step); within the bounds, a wrong multiplier in the second run -> later, in the
        first -> earlier. Bisection over b (from ``guess`` if given: steps of 1, 2, 4, ... until the direction
        turns, then bisection; measured slower here, so not used). Nothing
        guarantees that signal is monotone in b: a probe that points both ways ends the search, and only a
        certified probe is returned.

        Returns:
            ((U, working, residuals) or None, probes).
        """
        N = self.horizon
        grad, scale = np.empty(N), np.empty(N)
        probes = [0]

        def probe(b):
            working = np.full(N, tail, dtype=np.int8)
            working[:b] = first
            working[b] = 0
            U = self.plan_for(x0, working)
            primal, stat, dual = _kkt(self.A, self.B, self.K, self.weight, x0, U, working, self.limit, grad, scale)
            probes[0] += 1
            res = (primal, stat, dual, 0.0)
            if not self.certified(res) and stat > self.tol_s:
                res = self.kkt(x0, U, working)
            if self.certified(res):
                return 0, (U, working, res)
            beyond_first = first * U[b] > self.limit + self.tol_p
            beyond_second = tail != 0 and tail * U[b] > self.limit + self.tol_p
            if beyond_first or beyond_second:
                if tail != 0:
                    # The switch may have no free step: hold step b at the bound it crossed.
                    held = working.copy()
                    held[b] = first if beyond_first else tail
                    U_held = self.plan_for(x0, held)
                    res = self.kkt(x0, U_held, held)
                    probes[0] += 1
                    if self.certified(res):
                        return 0, (U_held, held, res)
                return (1 if beyond_first else -1), None
            wrong = working * grad > self.tol_d * scale
            later, earlier = bool(np.any(wrong[b + 1 :])), bool(np.any(wrong[:b]))
            return (None if later == earlier else 1 if later else -1), None

        lo, hi = 0, N - 1
        if guess is not None:
            b = min(max(int(guess), 0), N - 1)
            direction, found = probe(b)
            if direction is None or found is not None:
                return found, probes[0]
            lo, hi = (b + 1, N - 1) if direction > 0 else (0, b - 1)
        step = 1
        while guess is not None and lo <= hi:  # gallop away from the guess until the direction turns
            c = b + direction * step
            if not lo <= c <= hi:
                break
            d, found = probe(c)
            if d is None or found is not None:
                return found, probes[0]
            if d != direction:
                lo, hi = (b + 1, c - 1) if direction > 0 else (c + 1, b - 1)
                break
            b = c
            lo, hi = (b + 1, hi) if direction > 0 else (lo, b - 1)
            step *= 2
        while lo <= hi:
            c = (lo + hi) // 2
            d, found = probe(c)
            if d is None or found is not None:
                return found, probes[0]
            if d > 0:
                lo = c + 1
            else:
                hi = c - 1
        return None, probes[0]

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
