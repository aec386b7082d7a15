"""Linear MPC as a LeafSystem solving a MathematicalProgram every control step.

The QP over the horizon N (public order, x in rad and rad/s, u in N*m)::

    minimise   sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T P x_N + sum_{k=0}^{N-1} R u_k^2
    subject to x_{k+1} = Ad x_k + Bd u_k,  k = 0 .. N-1,  x_0 = the measured state
               |u_k| <= torque_limit

with P the DARE solution S (``terminal_cost="dare"``) or Q (``"none"``, so x_N is
weighted like every other stage). Three formulations of this one QP:

``active_set`` (the default, :class:`ActiveSetMpcProblem`)
    Exact and fast; see its docstring. Pre-stabilised condensed variables
    v_k = u_k + K x_k make the Hessian a multiple of the identity; an active-set
    loop solves, at each iteration, the MathematicalProgram restricted to the
    working set of saturated steps (equality constraints only, Drake's
    equality-constrained QP solver), and stops when the KKT conditions of the
    full QP hold. Needs ``terminal_cost="dare"``.
``sparse`` (:class:`MpcProblem`, the Drake baseline)
    States and inputs as decision variables, built once; each step changes only
    the right-hand side of the first dynamics constraint (``set_bounds``) and
    the pinned solver (Clarabel by default) re-parses and solves it.
``naive`` (:class:`NaiveMpcProblem`)
    The sparse program rebuilt from scratch at every step (for the benchmark).

FINDINGS.md measured that the plain condensed (U only) form has cond(H) ~ 6e10
at N = 200, and OSQP, Clarabel and SCS then return wrong inputs while reporting
success; none of the three formulations here is that one.

A solve whose own status is not "solved" (not only ``is_success()``, which is
true for OSQP's SOLVED_INACCURATE and Clarabel's AlmostSolved) is rejected, and
the controller falls back to saturated LQR for that step.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from pydrake.solvers import (
    ChooseBestSolver,
    ClarabelSolver,
    MakeSolver,
    MathematicalProgram,
    OsqpSolver,
    ScsSolver,
    SolverOptions,
)
from scipy.linalg import solve_triangular
from scipy.sparse.linalg import spsolve

from acrobot_drake.controllers import DiscreteController
from acrobot_drake.lqr import Design

_SOLVERS = {"clarabel": ClarabelSolver, "osqp": OsqpSolver, "scs": ScsSolver}


def solve_status_ok(solver_name: str, result) -> tuple[bool, str]:
    """Whether a result is a fully solved QP by the solver's own status.

    Returns:
        (ok, status): status is the solver's status as text, for messages.
    """
    if not result.is_success():
        return False, str(result.get_solution_result())
    details = result.get_solver_details()
    if solver_name == "clarabel":
        return details.status == "Solved", str(details.status)
    if solver_name == "osqp":
        return details.status_val == 1, f"osqp status_val {details.status_val}"  # 1 = OSQP_SOLVED
    if solver_name == "scs":
        return details.scs_status == 1, f"scs_status {details.scs_status}"  # 1 = SCS_SOLVED
    raise ValueError(f"unknown solver {solver_name!r}")


#: The formulations :func:`make_mpc_problem` builds, by name.
FORMULATIONS: tuple[str, ...] = ("active_set", "sparse", "naive")

#: Clarabel settings of the reference solve: gap and feasibility tolerances
#: 1e-12 instead of the default 1e-8.
_TIGHT_CLARABEL = ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio")


def _check_common(horizon: int, terminal_cost: str, solver: str) -> None:
    if isinstance(horizon, bool) or not isinstance(horizon, (int, np.integer)) or horizon < 1:
        raise ValueError(f"horizon must be an integer >= 1, got {horizon!r}")
    if terminal_cost not in ("dare", "none"):
        raise ValueError(f"terminal_cost must be 'dare' or 'none', got {terminal_cost!r}")
    if solver not in _SOLVERS:
        raise ValueError(f"solver must be one of {', '.join(_SOLVERS)}, got {solver!r}")


class MpcProblem:
    """The sparse MPC QP, built once and re-solved for each initial state.

    Decision variables: ``u`` (N,) and ``x`` (N, 4) holding x_1 .. x_N.
    """

    def __init__(
        self,
        *,
        design: Design,
        horizon: int,
        terminal_cost: str = "dare",
        solver: str = "clarabel",
        tight: bool = False,
        max_iterations: int | None = None,
    ):
        """
        Args:
            design: linear model, Q, R, the DARE solution and the torque limit.
            horizon: N >= 1 steps.
            terminal_cost: "dare" (x_N weighted by S) or "none" (by Q).
            solver: "clarabel", "osqp" or "scs".
            tight: Clarabel with 1e-12 tolerances (the benchmark's and tests'
                reference solve), instead of its defaults.
            max_iterations: Clarabel's iteration cap (its default, 200, if None).
        """
        _check_common(horizon, terminal_cost, solver)
        self.horizon = int(horizon)
        self.solver_name = solver
        self._solver = _SOLVERS[solver]()
        if not self._solver.available():
            raise RuntimeError(f"solver {solver!r} is not available in this Drake build")
        self._options = None
        if (tight or max_iterations is not None) and solver != "clarabel":
            raise ValueError("tight and max_iterations are Clarabel settings; use solver='clarabel'")
        if tight or max_iterations is not None:
            self._options = SolverOptions()
        if tight:
            for name in _TIGHT_CLARABEL:
                self._options.SetOption(self._solver.solver_id(), name, 1e-12)
        if max_iterations is not None:
            self._options.SetOption(self._solver.solver_id(), "max_iter", int(max_iterations))
        self._design = design
        self._terminal_cost = terminal_cost
        self._build()
        self.last_status = ""

    def _build(self) -> None:
        design, N = self._design, self.horizon
        Ad, Bd = design.model.Ad, design.model.Bd
        n = Ad.shape[0]
        self._Ad = Ad
        prog = MathematicalProgram()
        self._u = prog.NewContinuousVariables(N, "u")
        self._x = prog.NewContinuousVariables(N, n, "x")
        # x_1 - Bd u_0 = Ad x_0: the only x0-dependent constraint.
        self._initial = prog.AddLinearEqualityConstraint(
            np.hstack([np.eye(n), -Bd]), np.zeros(n), np.concatenate([self._x[0], [self._u[0]]])
        )
        for k in range(1, N):
            prog.AddLinearEqualityConstraint(
                np.hstack([np.eye(n), -Ad, -Bd]),
                np.zeros(n),
                np.concatenate([self._x[k], self._x[k - 1], [self._u[k]]]),
            )
        Q = design.Q
        terminal = design.S if self._terminal_cost == "dare" else Q
        for k in range(N - 1):
            prog.AddQuadraticCost(2.0 * Q, np.zeros(n), self._x[k], is_convex=True)
        prog.AddQuadraticCost(2.0 * terminal, np.zeros(n), self._x[N - 1], is_convex=True)
        prog.AddQuadraticCost(2.0 * float(design.R[0, 0]) * np.eye(N), np.zeros(N), self._u, is_convex=True)
        limit = design.torque_limit
        if np.isfinite(limit):
            prog.AddBoundingBoxConstraint(-limit, limit, self._u)
        self._prog = prog

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        """Solves from the public state x0 (4,).

        Returns:
            The optimal input sequence U (N,) in N*m, or None if the solver's
            status is not fully solved (the status is kept in ``last_status``).
        """
        rhs = self._Ad @ np.asarray(x0, dtype=float)
        self._initial.evaluator().set_bounds(rhs, rhs)
        result = self._solver.Solve(self._prog, None, self._options)
        ok, self.last_status = solve_status_ok(self.solver_name, result)
        if not ok:
            return None
        return np.asarray(result.GetSolution(self._u), dtype=float)


class NaiveMpcProblem(MpcProblem):
    """The sparse QP of :class:`MpcProblem`, rebuilt from scratch at every solve.

    What a first implementation usually does; kept for the benchmark, which
    shows what building the program once saves.
    """

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        self._build()
        return super().solve(x0)


class ReferenceMpcProblem:
    """The reference solve of the sparse QP, for the benchmark and the tests.

    Clarabel at 1e-12 tolerances on the sparse (x, u) program still leaves
    up to ~1e-6 N*m (5e-7 on the benchmark's states, which it reports) in a
    plan whose constraint is barely active (and at some states
    stops with InsufficientProgress: then Clarabel at its defaults is used).
    So its active set (steps within 1e-5, else 1e-4, N*m of the limit) is then
    polished: the (x, u) program
    with those inputs fixed at the limit is an equality-constrained QP, solved
    exactly by a sparse LU of its KKT matrix (SciPy, independent of Drake and
    of the pre-stabilised variables), and kept only if it satisfies the full
    QP's KKT conditions (every |u_k| <= limit, every fixed step's multiplier
    of the right sign). Otherwise Clarabel's plan is returned as it is;
    ``last_polished`` says which.
    """

    def __init__(
        self,
        *,
        design: Design,
        horizon: int,
        terminal_cost: str = "dare",
        tight_first: bool = True,
        max_iterations: int | None = None,
    ):
        """
        Args:
            design, horizon, terminal_cost: as :class:`MpcProblem`.
            tight_first: try Clarabel at 1e-12 before its defaults (the
                reference); False starts from the defaults and relies on the
                polish alone (the active-set MPC's faster safeguard).
            max_iterations: Clarabel's iteration cap for both solves (its default if None).
        """
        self._clarabel = (
            MpcProblem(
                design=design, horizon=horizon, terminal_cost=terminal_cost, tight=True, max_iterations=max_iterations
            )
            if tight_first
            else None
        )
        self._default = MpcProblem(
            design=design, horizon=horizon, terminal_cost=terminal_cost, max_iterations=max_iterations
        )
        N, n = int(horizon), design.model.Ad.shape[0]
        Ad, Bd, Q = design.model.Ad, design.model.Bd, design.Q
        terminal = design.S if terminal_cost == "dare" else Q
        self._N, self._n, self._Ad = N, n, Ad
        self._limit = float(design.torque_limit)
        # z = [x_1 .. x_N, u_0 .. u_{N-1}]; cost z^T H z / 2 with H = 2 blockdiag(Q.., P, R I).
        self._H = sp.block_diag([2.0 * Q] * (N - 1) + [2.0 * terminal, 2.0 * float(design.R[0, 0]) * sp.eye(N)])
        rows = []
        for k in range(N):  # x_{k+1} - Ad x_k - Bd u_k = (Ad x0 if k == 0)
            block_x = sp.lil_matrix((n, N * n))
            block_x[:, k * n : (k + 1) * n] = np.eye(n)
            if k > 0:
                block_x[:, (k - 1) * n : k * n] = -Ad
            block_u = sp.lil_matrix((n, N))
            block_u[:, k] = -Bd
            rows.append(sp.hstack([block_x, block_u]))
        self._dynamics = sp.vstack(rows).tocsr()
        self.last_polished = False
        self.last_unpolished: np.ndarray | None = None
        self.last_status = ""

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        """Solves from the public state x0 (4,).

        Returns:
            The plan U (N,) in N*m (polished if ``last_polished``), or None if
            Clarabel failed; ``last_unpolished`` keeps Clarabel's own plan.
        """
        x0 = np.asarray(x0, dtype=float)
        U = None
        if self._clarabel is not None:
            U = self._clarabel.solve(x0)
            self.last_status = self._clarabel.last_status
        if U is None:
            U = self._default.solve(x0)
            tight = f"tight: {self.last_status}; " if self._clarabel is not None else ""
            self.last_status = f"{tight}default: {self._default.last_status}"
        self.last_polished = False
        self.last_unpolished = U
        if U is None or not np.isfinite(self._limit):
            return U
        for threshold in (1e-5, 1e-4):
            polished = self._polish(x0, np.flatnonzero(np.abs(U) >= self._limit - threshold), np.sign(U))
            if polished is not None:
                self.last_polished = True
                return polished
        return U

    def _polish(self, x0: np.ndarray, fixed: np.ndarray, sign: np.ndarray) -> np.ndarray | None:
        """The exact minimiser with ``fixed`` steps at the limit, if it passes the KKT checks."""
        N, n, limit = self._N, self._n, self._limit
        signs = sign[fixed]
        fix = sp.csr_matrix(
            (np.ones(fixed.size), (np.arange(fixed.size), N * n + fixed)), shape=(fixed.size, N * n + N)
        )
        A = sp.vstack([self._dynamics, fix]).tocsc()
        b = np.concatenate([self._Ad @ x0, np.zeros(n * (N - 1)), signs * limit])
        kkt = sp.bmat([[self._H, A.T], [A, None]]).tocsc()
        solution = spsolve(kkt, np.concatenate([np.zeros(N * n + N), b]))
        z, multipliers = solution[: N * n + N], solution[N * n + N :]
        polished = z[N * n :]
        # Stationarity H z + A^T nu = 0: a step fixed at +limit needs nu >= 0
        # (its bound pushes u down), at -limit nu <= 0.
        nu = multipliers[n * N :]
        tol = 1e-9 * max(1.0, float(np.abs(nu).max()) if nu.size else 1.0)
        if np.all(np.isfinite(polished)) and np.abs(polished).max() <= limit + 1e-9 and np.all(nu * signs >= -tol):
            return polished
        return None


def _equality_qp_solver():
    """Drake's equality-constrained QP solver (closed-form KKT solve).

    pydrake does not bind its class, so it is made from its id, which
    ``ChooseBestSolver`` returns for a program with a convex quadratic cost and
    linear equality constraints only.
    """
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(1)
    prog.AddQuadraticCost(np.eye(1), np.zeros(1), v, is_convex=True)
    prog.AddLinearEqualityConstraint(np.ones((1, 1)), [0.0], v)
    return MakeSolver(ChooseBestSolver(prog))


class ActiveSetMpcProblem:
    """The same QP, exactly, in pre-stabilised variables, solved by an active set.

    **Reformulation.** With (K, S) the DLQR gain and DARE solution and
    v_k = u_k + K x_k, the dynamics become x_{k+1} = (Ad - Bd K) x_k + Bd v_k
    and, for every input sequence (completing the square with the DARE),

        sum_{k<N} (x_k^T Q x_k + R u_k^2) + x_N^T S x_N
            = x_0^T S x_0 + (R + Bd^T S Bd) sum_{k<N} v_k^2,

    so minimising the MPC cost is minimising ||v||^2: a Hessian proportional
    to the identity, whatever cond(S) (~3e5 here). The inputs are
    u = f(x0) + L v, with f_k = -K (Ad - Bd K)^k x0 the LQR plan and L unit
    lower-triangular (L[k, j] = -K (Ad - Bd K)^(k-1-j) Bd), and the torque limit
    is -u_max <= f + L v <= u_max. The map v -> u is a bijection, so this QP
    and the sparse one have the same minimiser.

    **Which variables the limit binds on.** Only the saturated steps matter:
    if the working set W of steps held at +-u_max is the optimal active set,
    then v_j = 0 beyond its last index, and v is the solution of the
    equality-constrained QP min ||v||^2 s.t. (f + L v)_i = s_i u_max, i in W.
    Each iteration builds that small MathematicalProgram (variables up to
    v_max(W) only; a saturated prefix of W fixes its own v by forward
    substitution, so those are not variables at all) and solves it with
    Drake's equality-constrained QP solver (one KKT solve), then checks the
    full QP's KKT conditions: every step's
    |u_k| <= u_max (primal) and every multiplier of the right sign (dual).
    Only when both hold is a plan returned: it is the QP's optimum, not an
    approximation.

    Primal-dual active-set steps move W (violated steps join, wrong-signed
    ones leave, all at once), from the previous step's W shifted by one
    sample (a warm start) or from the steps where the LQR plan f exceeds the
    limit: usually one program per control step. Such steps can cycle, so on
    a repeated W, after ``max_iterations``, or when a working set spans so
    much of the horizon that the equality-constrained solve comes back
    inexact (checked on every solve), the reference solve
    (:class:`ReferenceMpcProblem`, Clarabel capped at 50 iterations, then
    polished; ~10-30 ms) answers the step; ``safeguard_solves`` counts those.
    (A primal
    active-set phase between the two, one step joining or leaving per
    iteration, was tried and dropped: on such states each of its iterations
    costs a long working set's solve and it rarely finished.)

    With no active limit (W empty) the program has no constraint and its
    solution v = 0 is the LQR plan.

    Attributes:
        last_iterations: active-set iterations (programs solved) of the last
            solve. safeguard_solves: solves handed to the reference solve.
        last_status: "Solved", or why the last solve failed.
    """

    def __init__(
        self,
        *,
        design: Design,
        horizon: int,
        max_iterations: int = 8,
    ):
        """
        Args:
            design: linear model, Q, R, DLQR (K, S) and torque limit.
            horizon: N >= 1 steps.
            max_iterations: active-set iterations before the safeguard solve.
                Near upright one to three suffice (measured on the 500
                closed-loop states under a 3 N*m limit: at most 3); the cap bounds
                the time a hopeless state (far from upright, its plan saturated
                over most of the horizon) spends before the safeguard.
        """
        _check_common(horizon, "dare", "clarabel")
        N = self.horizon = int(horizon)
        Ad, Bd, K, S = design.model.Ad, design.model.Bd, design.K, design.S
        closed = Ad - Bd @ K
        F = np.empty((N, Ad.shape[0]))  # row k: -K (Ad - Bd K)^k
        h = np.empty(N)  # h_m = K (Ad - Bd K)^m Bd
        power = np.eye(Ad.shape[0])
        for k in range(N):
            F[k] = -(K @ power)[0]
            h[k] = (K @ power @ Bd)[0, 0]
            power = closed @ power
        L = np.eye(N)
        for k in range(1, N):
            L[k, :k] = -h[k - 1 :: -1]
        self._F, self._L = F, L
        self._weight = float(design.R[0, 0] + (Bd.T @ S @ Bd)[0, 0])  # R + Bd^T S Bd, 1/(N*m)^2
        self._limit = float(design.torque_limit)
        self._design = design
        self._solver = _equality_qp_solver()
        self._max_iterations = int(max_iterations)
        self._safeguard: ReferenceMpcProblem | None = None
        self._working: dict[int, float] = {}  # step -> +1 (at +u_max) or -1 (at -u_max)
        self.last_iterations = 0
        self.safeguard_solves = 0
        self.last_status = ""

    def reset(self) -> None:
        """Forgets the warm start (the next solve starts cold)."""
        self._working = {}

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        """Solves from the public state x0 (4,).

        Returns:
            The optimal input sequence U (N,) in N*m, or None if even the
            safeguard solve failed (``last_status`` says why).
        """
        x0 = np.asarray(x0, dtype=float)
        f = self._F @ x0  # the LQR plan, N*m
        self.last_iterations = 0
        if not np.isfinite(self._limit):
            self.last_iterations = 1
            self.last_status = "Solved"
            return self._solve_working_set(f, {})[0]
        working = {i - 1: s for i, s in self._working.items() if i >= 1}
        if not working:
            working = {int(i): float(np.sign(f[i])) for i in np.flatnonzero(np.abs(f) > self._limit + self._primal_tol)}
        u, working = self._primal_dual(f, working)
        if u is None:
            return self._safeguard_solve(x0)
        self._working = working
        self.last_status = "Solved"
        return u

    @property
    def _primal_tol(self) -> float:
        # A step counts as over the limit beyond 1e-9 relative: far above the
        # KKT solve's rounding (~1e-13 relative here), far below what matters.
        return 1e-9 * max(1.0, self._limit)

    def _wrong_sign(self, duals: dict[int, float], working: dict[int, float]) -> list[int]:
        """Steps of W whose multiplier has the wrong sign.

        A step held at +u_max must have a shadow price d(cost)/d(bound) <= 0
        (else releasing it would lower the cost), one at -u_max >= 0.
        """
        if not duals:
            return []
        tol = 1e-9 * max(1.0, max(abs(d) for d in duals.values()))
        return [i for i, d in duals.items() if d * working[i] > tol]

    def _primal_dual(self, f: np.ndarray, working: dict[int, float]):
        """Primal-dual active-set steps: all violated steps join W, all
        wrong-signed ones leave, at once. Fast from a good warm start (one
        iteration in most closed-loop steps) but not guaranteed to converge,
        so it gives up on a repeated W or after ``max_iterations``.

        Returns:
            (u, W): the optimum and its W, or (None, W) if it gave up or an
            equality-constrained solve failed or came back inexact.
        """
        seen = set()
        for _ in range(self._max_iterations):
            key = frozenset(working.items())
            if key in seen:
                break
            seen.add(key)
            u, duals = self._solve_working_set(f, working)
            self.last_iterations += 1
            if u is None:
                break
            leave = self._wrong_sign(duals, working)
            join = [int(i) for i in np.flatnonzero(np.abs(u) > self._limit + self._primal_tol) if int(i) not in working]
            if not leave and not join:
                return u, working
            working = {i: s for i, s in working.items() if i not in leave}
            working.update({i: float(np.sign(u[i])) for i in join})
        return None, working

    def _solve_working_set(self, f: np.ndarray, working: dict[int, float]):
        """min ||v||^2 s.t. (f + L v)_i = s_i u_max for i in W.

        The saturated prefix of W (steps 0 .. p-1, all held at the limit: the
        usual shape while the motor saturates) fixes v_0 .. v_{p-1} outright,
        by forward substitution in the unit lower-triangular L; they are not
        decision variables. The MathematicalProgram holds the rest, v_p ..
        v_max(W), with W's later steps as equality constraints (Drake's
        equality-constrained QP solver; none after a pure prefix, whose
        program then has the single free v_p = 0). The prefix's multipliers
        follow from stationarity, 2 (R + Bd^T S Bd) v = L_W^T lambda, by back
        substitution.

        Returns:
            (u, duals): the inputs f + L v (N,), and step -> the constraint's
            multiplier (Drake's sign convention: d cost / d bound); (None,
            None) if the solve fails or comes back inexact.
        """
        L, limit, N = self._L, self._limit, self.horizon
        v0 = np.zeros(0)
        steps = np.array(sorted(working), dtype=int)
        signs = np.array([working[i] for i in steps])
        p = int(np.sum(steps == np.arange(steps.size)))  # length of the prefix 0 .. p-1 in W
        fixed = solve_triangular(L[:p, :p], signs[:p] * limit - f[:p], lower=True, unit_diagonal=True) if p else v0
        tail, tail_signs = steps[p:], signs[p:]
        m = int(steps[-1]) + 1 if tail.size else min(p + 1, N)  # v_j = 0 beyond the last step of W
        v = np.zeros(m)
        v[:p] = fixed
        tail_duals = np.zeros(0)
        if m > p:
            prog = MathematicalProgram()
            free = prog.NewContinuousVariables(m - p, "v")
            prog.AddQuadraticCost(2.0 * self._weight * np.eye(m - p), np.zeros(m - p), free, is_convex=True)
            binding, options = None, None
            if tail.size:
                rhs = tail_signs * limit - f[tail] - L[tail, :p] @ fixed
                binding = prog.AddLinearEqualityConstraint(L[tail, p:m], rhs, free)
                # The solver checks its KKT residual against an absolute 1e-12
                # by default, which rounding exceeds once the right-hand side
                # reaches ~100 N*m (far from upright); scale it. The plan is
                # checked against the limit below, to 1e-9 relative.
                options = SolverOptions()
                options.SetOption(
                    self._solver.solver_id(), "FeasibilityTol", 1e-11 * max(1.0, float(np.abs(rhs).max()))
                )
            result = self._solver.Solve(prog, None, options)
            if not result.is_success():
                self.last_status = f"equality-constrained QP: {result.get_solution_result()}"
                return None, None
            v[p:] = result.GetSolution(free)
            if binding is not None:
                tail_duals = np.asarray(result.GetDualSolution(binding), dtype=float)
        u = f + L[:, :m] @ v
        if steps.size:
            # The solver's KKT solve squares cond(L_W) (~5e5 at N = 200), so a
            # long working set far from upright can come back inexact: verify.
            residual = float(np.abs(u[steps] - signs * limit).max())
            if residual > self._primal_tol:
                self.last_status = f"equality-constrained QP inexact: residual {residual:.3g} N*m on {steps.size} steps"
                return None, None
        prefix_duals = v0
        if p:
            stationarity = 2.0 * self._weight * fixed - L[tail, :p].T @ tail_duals
            prefix_duals = solve_triangular(L[:p, :p], stationarity, trans="T", lower=True, unit_diagonal=True)
        duals = dict(zip(steps.tolist(), np.concatenate([prefix_duals, tail_duals]).tolist(), strict=True))
        return u, duals

    def _safeguard_solve(self, x0: np.ndarray) -> np.ndarray | None:
        if self._safeguard is None:
            # Clarabel needs 10-25 iterations near upright; 50 bounds the time
            # a hopeless state far from upright can take.
            self._safeguard = ReferenceMpcProblem(design=self._design, horizon=self.horizon, max_iterations=50)
        self.safeguard_solves += 1
        self._working = {}
        U = self._safeguard.solve(x0)
        self.last_status = f"safeguard: {self._safeguard.last_status}"
        return U


def make_mpc_problem(*, design: Design, horizon: int, terminal_cost: str, solver: str, formulation: str):
    """Builds the named formulation of the MPC QP (all have ``solve(x0) -> U | None``).

    Raises:
        ValueError: unknown formulation, or ``active_set`` without the DARE
            terminal cost its reformulation rests on.
    """
    if formulation == "active_set":
        if terminal_cost != "dare":
            raise ValueError(
                "mpc.formulation 'active_set' needs mpc.terminal_cost 'dare' (its cost identity uses the DARE "
                f"solution), got {terminal_cost!r}; use formulation 'sparse'"
            )
        return ActiveSetMpcProblem(design=design, horizon=horizon)
    if formulation == "sparse":
        return MpcProblem(design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver)
    if formulation == "naive":
        return NaiveMpcProblem(design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver)
    raise ValueError(f"mpc.formulation must be one of {', '.join(FORMULATIONS)}, got {formulation!r}")


class MpcController(DiscreteController):
    """The MathematicalProgram MPC; applies the first input of each solution.

    Ports as every :class:`~acrobot_drake.controllers.DiscreteController`.
    """

    solves_optimisation = True

    def __init__(
        self,
        *,
        design: Design,
        dt: float,
        horizon: int,
        terminal_cost: str,
        solver: str,
        formulation: str = "active_set",
        problem=None,
    ):
        """
        Args:
            design, dt: as every DiscreteController.
            horizon, terminal_cost, solver, formulation: as ``MpcConfig``.
            problem: a ready-made formulation to use instead (anything with
                ``solve(x0) -> U | None``), e.g. the tight-tolerance reference.
        """
        super().__init__(design=design, dt=dt)
        if problem is None:
            problem = make_mpc_problem(
                design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver, formulation=formulation
            )
        self._problem = problem

    @property
    def problem(self):
        return self._problem

    def _compute(self, context, x, discrete_state) -> float | None:
        U = self._problem.solve(x)
        if U is None:
            return None
        # An interior-point solution may sit a hair (~1e-9 N*m) outside its
        # bounds; the applied torque never does.
        limit = self.design.torque_limit
        return float(np.clip(U[0], -limit, limit))
