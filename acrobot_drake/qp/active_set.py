"""The MPC QP in pre-stabilised variables, solved exactly by an active-set method."""

from __future__ import annotations

import numpy as np
from pydrake.solvers import ChooseBestSolver, MakeSolver, MathematicalProgram, SolverOptions
from scipy.linalg import solve_triangular

from acrobot_drake.design import Design
from acrobot_drake.qp.reference import ReferenceMpcProblem
from acrobot_drake.qp.sparse import check_common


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
        check_common(horizon, "dare", "clarabel")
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
        # Read-outs of the last solve, never inputs to the next (the caller
        # keeps the warm start: the controller in its Context).
        self.last_working: dict[int, float] = {}  # step -> +1 (at +u_max) or -1 (at -u_max)
        self.last_iterations = 0
        self.last_safeguard = False
        self.safeguard_solves = 0
        self.last_status = ""

    def solve(self, x0: np.ndarray, working: dict[int, float] | None = None) -> np.ndarray | None:
        """Solves from the public state x0 (4,).

        Args:
            x0: public state, rad and rad/s.
            working: the warm start, the optimal working set of the previous
                control step (``last_working`` after that solve; it is
                shifted by one sample here), or None to start cold from the
                steps where the LQR plan exceeds the limit.

        Returns:
            The optimal input sequence U (N,) in N*m, or None if even the
            safeguard solve failed (``last_status`` says why).
        """
        x0 = np.asarray(x0, dtype=float)
        f = self._F @ x0  # the LQR plan, N*m
        self.last_iterations = 0
        self.last_safeguard = False
        self.last_working = {}
        if not np.isfinite(self._limit):
            self.last_iterations = 1
            self.last_status = "Solved"
            return self._solve_working_set(f, {})[0]
        working = {i - 1: s for i, s in (working or {}).items() if i >= 1}
        if not working:
            working = {int(i): float(np.sign(f[i])) for i in np.flatnonzero(np.abs(f) > self._limit + self._primal_tol)}
        u, working = self._primal_dual(f, working)
        if u is None:
            return self._safeguard_solve(x0)
        self.last_working = working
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
        self.last_safeguard = True
        U = self._safeguard.solve(x0)
        self.last_status = f"safeguard: {self._safeguard.last_status}"
        return U
