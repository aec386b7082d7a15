"""Linear MPC as a LeafSystem solving a MathematicalProgram every control step.

The QP over the horizon N (public order, x in rad and rad/s, u in N*m)::

    minimise   sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T P x_N + sum_{k=0}^{N-1} R u_k^2
    subject to x_{k+1} = Ad x_k + Bd u_k,  k = 0 .. N-1,  x_0 = the measured state
               |u_k| <= torque_limit

with P the DARE solution S (``terminal_cost="dare"``) or Q (``"none"``, so x_N is
weighted like every other stage). The (x, u) "sparse" form is kept on purpose:
FINDINGS.md measured that the condensed (U only) form has cond(H) ~ 6e10 at
N = 200, and OSQP, Clarabel and SCS then return wrong inputs while reporting
success.

The program is built once. Each step only changes the right-hand side of the
first dynamics constraint, ``x_1 - Bd u_0 = Ad x_0``, through ``set_bounds``; the
solver (pinned, never ``Solve()``'s pick) re-parses it. A solve whose own status
is not "solved" (not only ``is_success()``, which is true for OSQP's
SOLVED_INACCURATE and Clarabel's AlmostSolved) is rejected, and the controller
falls back to saturated LQR for that step.
"""

from __future__ import annotations

import numpy as np
from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, ScsSolver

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


class MpcProblem:
    """The sparse MPC QP, built once and re-solved for each initial state.

    Decision variables: ``u`` (N,) and ``x`` (N, 4) holding x_1 .. x_N.
    """

    def __init__(self, *, design: Design, horizon: int, terminal_cost: str = "dare", solver: str = "clarabel"):
        """
        Args:
            design: linear model, Q, R, the DARE solution and the torque limit.
            horizon: N >= 1 steps.
            terminal_cost: "dare" (x_N weighted by S) or "none" (by Q).
            solver: "clarabel", "osqp" or "scs".
        """
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        if terminal_cost not in ("dare", "none"):
            raise ValueError(f"terminal_cost must be 'dare' or 'none', got {terminal_cost!r}")
        if solver not in _SOLVERS:
            raise ValueError(f"solver must be one of {', '.join(_SOLVERS)}, got {solver!r}")
        Ad, Bd = design.model.Ad, design.model.Bd
        n = Ad.shape[0]
        self.horizon = N = int(horizon)
        self.solver_name = solver
        self._solver = _SOLVERS[solver]()
        if not self._solver.available():
            raise RuntimeError(f"solver {solver!r} is not available in this Drake build")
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
        terminal = design.S if terminal_cost == "dare" else Q
        for k in range(N - 1):
            prog.AddQuadraticCost(2.0 * Q, np.zeros(n), self._x[k], is_convex=True)
        prog.AddQuadraticCost(2.0 * terminal, np.zeros(n), self._x[N - 1], is_convex=True)
        prog.AddQuadraticCost(2.0 * float(design.R[0, 0]) * np.eye(N), np.zeros(N), self._u, is_convex=True)
        limit = design.torque_limit
        if np.isfinite(limit):
            prog.AddBoundingBoxConstraint(-limit, limit, self._u)
        self._prog = prog
        self.last_status = ""

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        """Solves from the public state x0 (4,).

        Returns:
            The optimal input sequence U (N,) in N*m, or None if the solver's
            status is not fully solved (the status is kept in ``last_status``).
        """
        rhs = self._Ad @ np.asarray(x0, dtype=float)
        self._initial.evaluator().set_bounds(rhs, rhs)
        result = self._solver.Solve(self._prog)
        ok, self.last_status = solve_status_ok(self.solver_name, result)
        if not ok:
            return None
        return np.asarray(result.GetSolution(self._u), dtype=float)


class MpcController(DiscreteController):
    """The MathematicalProgram MPC; applies the first input of each solution.

    Ports as every :class:`~acrobot_drake.controllers.DiscreteController`.
    """

    solves_optimisation = True

    def __init__(self, *, design: Design, dt: float, horizon: int, terminal_cost: str, solver: str):
        super().__init__(design=design, dt=dt)
        self._problem = MpcProblem(design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver)

    @property
    def problem(self) -> MpcProblem:
        return self._problem

    def _compute(self, context, x, discrete_state) -> float | None:
        U = self._problem.solve(x)
        if U is None:
            return None
        # An interior-point solution may sit a hair (~1e-9 N*m) outside its
        # bounds; the applied torque never does.
        limit = self.design.torque_limit
        return float(np.clip(U[0], -limit, limit))
