"""A high-precision referee for the MPC QP: the plan of a working set and the full QP's KKT conditions in mpmath.

The double-precision solvers (:mod:`acrobot_drake.qp.exact`, :mod:`acrobot_drake.qp.reference`) cannot always
decide between two plans at long horizons: a free step before a long held run has a cost curvature of ~1e41 at
N = 800, so the rounding of u alone (1e-16 N*m) leaves gradients far above any multiplier. This module decides
in arbitrary precision (mpmath, 100 significant digits by default), independently of the solvers' formulation:

- the data are the program's own (Ad, Bd, Q, R, S, limit, N, read by :func:`~acrobot_drake.qp.exact.
  qp_arrays_from_program` from the sparse MathematicalProgram), every double converted exactly;
- the plan of a working set W (steps held at -limit / free / +limit) is the exact minimiser of the QP restricted
  to W, by a plain backward Riccati recursion on the original cost (Q, R, S; no gain K, no pre-stabilisation);
- the certificate is independent of that recursion: the plan is rolled out, the full cost's gradient w.r.t.
  every u_j is computed by an adjoint pass, and the KKT conditions are checked (|u| <= limit on free steps, zero
  gradient on free steps, multipliers of the right sign on held steps) together with the cost;
- :meth:`Referee.check` runs everything at ``digits`` and again at twice that, and reports how far the two
  agree, so that the precision itself is checked (``agreement``: digits of u_0 and of the cost that agree).

It is slow (seconds per working set at N = 800, pure Python) and meant for tests and analysis, not the loop.
:meth:`Referee.solve` runs one-per-run active-set iterations from a start W, each step refereed, for the case
where no candidate certifies.
"""

from __future__ import annotations

import dataclasses

import mpmath
import numpy as np

from acrobot_drake.qp.exact import qp_arrays_from_program


@dataclasses.dataclass(frozen=True)
class RefereeVerdict:
    """The high-precision verdict on one working set.

    Attributes:
        U: the restricted optimum (N,) rounded to double, N*m.
        cost: the full QP's cost of that plan (the program's objective), as an mpf at the working precision.
        primal: max (|u_k| - limit)+ over free steps, N*m (mpf; 0 if feasible).
        stationarity: max |dJ/du_k| over free steps, relative to the largest term of that gradient (mpf; the
            working precision's rounding, ~10^-(digits - amplification), if the recursion is exact).
        dual: max wrong-signed multiplier over held steps, relative like ``stationarity`` (mpf; 0 if all right).
        min_multiplier: min over held steps of s_k * (-dJ/du_k) (mpf), the smallest right-signed multiplier (its
            margin from zero, in cost units per N*m; negative means a wrong sign).
        certified: primal <= 1e-12 * limit, stationarity <= 1e-20 and dual == 0.
        agreement: significant digits on which u_0 and the cost agree between ``digits`` and 2 * ``digits``
            (min of the two), or None when the check ran at one precision only.
        multipliers: the held steps' multipliers s_k * (-dJ/du_k) (N,) rounded to double (0 on free steps).
    """

    U: np.ndarray
    cost: object
    primal: object
    stationarity: object
    dual: object
    min_multiplier: object
    certified: bool
    agreement: float | None
    multipliers: np.ndarray


class Referee:
    """The MPC QP in arbitrary precision, for deciding between candidate plans.

    Use::

        referee = Referee.from_program(MpcProblem(design=design, horizon=800))
        verdict = referee.check(x0, working)   # working (N,) int8 in {-1, 0, 1}
        verdict.certified, verdict.cost, verdict.U[0]
    """

    def __init__(self, *, Ad, Bd, Q, R, S, torque_limit: float, horizon: int, digits: int = 100, **_unused):
        """
        Args:
            Ad (4, 4), Bd (4, 1), Q (4, 4), R (1, 1), S (4, 4): the program's data (public order), exact doubles.
            torque_limit: N*m. horizon: N.
            digits: significant decimal digits of the working precision (its double is the cross-check).
        """
        self.n = np.asarray(Ad).shape[0]
        self.horizon = int(horizon)
        self.limit = float(torque_limit)
        self.digits = int(digits)
        self._data = {
            "A": np.asarray(Ad, float),
            "B": np.asarray(Bd, float).reshape(-1),
            "Q": np.asarray(Q, float),
            "S": np.asarray(S, float),
            "r": float(np.asarray(R, float).reshape(-1)[0]),
        }

    @classmethod
    def from_program(cls, problem, digits: int = 100) -> Referee:
        """From an :class:`~acrobot_drake.qp.MpcProblem`'s MathematicalProgram (the single source of the data)."""
        return cls(**qp_arrays_from_program(problem), digits=digits)

    # -- arithmetic at the current mpmath precision --------------------------------------------------------------

    def _mp_data(self):
        d = self._data
        mpf = mpmath.mpf
        A = [[mpf(float(v)) for v in row] for row in d["A"]]
        B = [mpf(float(v)) for v in d["B"]]
        Q = [[mpf(float(v)) for v in row] for row in d["Q"]]
        S = [[mpf(float(v)) for v in row] for row in d["S"]]
        return A, B, Q, S, mpf(d["r"])

    def _plan(self, x0, working):
        """The restricted optimum (list of N mpf) by the backward recursion on V_k(x) = x^T P x + 2 p^T x + c."""
        A, B, Q, S, r = self._mp_data()
        n, N = self.n, self.horizon
        fdot = mpmath.fdot
        lim = mpmath.mpf(self.limit)
        P = [row[:] for row in S]
        p = [mpmath.mpf(0)] * n
        gains = [None] * N
        for k in range(N - 1, -1, -1):
            PA = [[fdot([(P[i][m], A[m][j]) for m in range(n)]) for j in range(n)] for i in range(n)]
            ApA = [[fdot([(A[m][i], PA[m][j]) for m in range(n)]) for j in range(n)] for i in range(n)]
            PB = [fdot([(P[i][m], B[m]) for m in range(n)]) for i in range(n)]
            s = int(working[k])
            if s != 0:
                c = s * lim
                t = [PB[i] * c + p[i] for i in range(n)]
                p_new = [fdot([(A[m][i], t[m]) for m in range(n)]) for i in range(n)]
                P_new = ApA
            else:
                h = r + fdot([(B[i], PB[i]) for i in range(n)])
                g = [fdot([(A[m][i], PB[m]) for m in range(n)]) for i in range(n)]  # A^T P B
                b = fdot([(B[i], p[i]) for i in range(n)])
                gains[k] = (g, b, h)
                P_new = [[ApA[i][j] - g[i] * g[j] / h for j in range(n)] for i in range(n)]
                p_new = [fdot([(A[m][i], p[m]) for m in range(n)]) - g[i] * b / h for i in range(n)]
            if k >= 1:  # stage cost x_k^T Q x_k for k >= 1 (x_0 is fixed; the program has no x_0 term)
                P_new = [[P_new[i][j] + Q[i][j] for j in range(n)] for i in range(n)]
            P = [[(P_new[i][j] + P_new[j][i]) / 2 for j in range(n)] for i in range(n)]
            p = p_new
        x = [mpmath.mpf(float(v)) for v in x0]
        U = []
        for k in range(N):
            s = int(working[k])
            if s != 0:
                u = s * lim
            else:
                g, b, h = gains[k]
                u = -(fdot([(g[i], x[i]) for i in range(n)]) + b) / h
            U.append(u)
            x = [fdot([(A[i][j], x[j]) for j in range(n)]) + B[i] * u for i in range(n)]
        return U

    def _kkt(self, x0, U, working):
        """(cost, primal, stationarity, dual, min multiplier, multipliers) of the plan U (mpf list)."""
        A, B, Q, S, r = self._mp_data()
        n, N = self.n, self.horizon
        fdot = mpmath.fdot
        lim = mpmath.mpf(self.limit)
        xs = [[mpmath.mpf(float(v)) for v in x0]]
        for k in range(N):
            x = xs[-1]
            xs.append([fdot([(A[i][j], x[j]) for j in range(n)]) + B[i] * U[k] for i in range(n)])
        cost = r * fdot([(u, u) for u in U])
        for k in range(1, N):
            x = xs[k]
            cost += fdot([(x[i], fdot([(Q[i][j], x[j]) for j in range(n)])) for i in range(n)])
        xN = xs[N]
        cost += fdot([(xN[i], fdot([(S[i][j], xN[j]) for j in range(n)])) for i in range(n)])
        # Adjoint: lam_N = 2 S x_N, lam_k = 2 Q x_k + A^T lam_{k+1}; dJ/du_j = 2 r u_j + B^T lam_{j+1}.
        lam = [2 * fdot([(S[i][j], xN[j]) for j in range(n)]) for i in range(n)]
        lam_abs = [abs(v) for v in lam]
        primal = stat = dual = mpmath.mpf(0)
        min_mult = mpmath.inf
        mult = np.zeros(N)
        for j in range(N - 1, -1, -1):
            grad = 2 * r * U[j] + fdot([(B[i], lam[i]) for i in range(n)])
            scale = abs(2 * r * U[j]) + sum(abs(B[i]) * lam_abs[i] for i in range(n)) + mpmath.mpf(10) ** -300
            s = int(working[j])
            if s == 0:
                primal = max(primal, abs(U[j]) - lim)
                stat = max(stat, abs(grad) / scale)
            else:
                m = -s * grad  # held at +limit: multiplier -grad >= 0; at -limit: grad >= 0
                mult[j] = float(m)
                min_mult = min(min_mult, m)
                if m < 0:
                    dual = max(dual, -m / scale)
            if j >= 1:
                x = xs[j]
                Qx = [2 * fdot([(Q[i][l], x[l]) for l in range(n)]) for i in range(n)]
                lam_new = [Qx[i] + fdot([(A[m][i], lam[m]) for m in range(n)]) for i in range(n)]
                lam_abs = [abs(Qx[i]) + sum(abs(A[m][i]) * lam_abs[m] for m in range(n)) for i in range(n)]
                lam = lam_new
        return cost, primal, stat, dual, min_mult, mult

    def _verdict_at(self, x0, working, digits):
        with mpmath.workdps(digits):
            U = self._plan(x0, working)
            cost, primal, stat, dual, min_mult, mult = self._kkt(x0, U, working)
            certified = bool(primal <= 1e-12 * self.limit and stat <= mpmath.mpf(10) ** -20 and dual == 0)
            return U, cost, primal, stat, dual, min_mult, certified, mult

    def check(self, x0, working, cross_check: bool = True) -> RefereeVerdict:
        """The restricted optimum of ``working`` and its KKT verdict, at ``digits`` (and 2 ``digits`` if
        ``cross_check``, reporting their agreement)."""
        working = np.asarray(working, dtype=np.int8)
        if working.shape != (self.horizon,):
            raise ValueError(f"working must have shape ({self.horizon},), got {working.shape}")
        U, cost, primal, stat, dual, min_mult, certified, mult = self._verdict_at(x0, working, self.digits)
        agreement = None
        if cross_check:
            U2, cost2, *_ = self._verdict_at(x0, working, 2 * self.digits)
            with mpmath.workdps(2 * self.digits):

                def digits_of(a, b):
                    if a == b:
                        return float(2 * self.digits)
                    return float(-mpmath.log10(abs(a - b) / max(abs(b), mpmath.mpf(10) ** -300)))

                agreement = min(digits_of(U[0], U2[0]), digits_of(cost, cost2))
        return RefereeVerdict(
            U=np.array([float(u) for u in U]),
            cost=cost,
            primal=primal,
            stationarity=stat,
            dual=dual,
            min_multiplier=min_mult,
            certified=certified,
            agreement=agreement,
            multipliers=mult,
        )

    def cost_of(self, x0, U) -> object:
        """The full QP's cost of a given double plan U (N,), exactly at ``digits`` (an mpf)."""
        with mpmath.workdps(self.digits):
            Um = [mpmath.mpf(float(u)) for u in U]
            return self._kkt(x0, Um, np.zeros(self.horizon, dtype=np.int8))[0]

    def solve(self, x0, start, max_iterations: int = 50) -> tuple[np.ndarray, RefereeVerdict, int]:
        """One-per-run active-set iterations from the working set ``start``, every iterate refereed here.

        Violated free steps join the working set; in each run of steps held at one bound, the step with the most
        wrong multiplier leaves. Returns (working set, its verdict, iterations); the verdict says whether the
        last iterate is certified (not when the cap was reached first).
        """
        working = np.array(start, dtype=np.int8)
        N = self.horizon
        verdict = None
        for it in range(1, max_iterations + 1):
            verdict = self.check(x0, working, cross_check=False)
            if verdict.certified:
                return working, verdict, it
            U, mult = verdict.U, verdict.multipliers
            new = working.copy()
            tol = self.limit * 1e-12
            for k in range(N):
                if working[k] == 0 and abs(U[k]) > self.limit + tol:
                    new[k] = 1 if U[k] > 0 else -1
            k = 0
            while k < N:
                s = working[k]
                if s == 0:
                    k += 1
                    continue
                j, worst, worst_value = k, -1, 0.0
                while j < N and working[j] == s:
                    if mult[j] < worst_value:
                        worst, worst_value = j, mult[j]
                    j += 1
                if worst >= 0:
                    new[worst] = 0
                k = j
            if np.array_equal(new, working):
                break
            working = new
        return working, verdict, it
