"""The MPC QP as a sparse MathematicalProgram over states and inputs (the Drake baseline).

Decision variables x_1 .. x_N and u_0 .. u_{N-1}; the dynamics are equality
constraints, the torque limit a bounding box. :class:`MpcProblem` builds the
program once and changes only the right-hand side of the first dynamics
constraint per solve; :class:`NaiveMpcProblem` rebuilds it every solve.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, ScsSolver, SolverOptions

from acrobot_drake.design import Design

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

#: Clarabel settings of the reference solve: gap and feasibility tolerances
#: 1e-12 instead of the default 1e-8.
_TIGHT_CLARABEL = ("tol_gap_abs", "tol_gap_rel", "tol_feas", "tol_ktratio")


def check_common(horizon: int, terminal_cost: str, solver: str) -> None:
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
        check_common(horizon, terminal_cost, solver)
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
