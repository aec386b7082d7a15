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

It was measured here (docs/benchmark.md) that the plain condensed (U only) form has cond(H) ~ 6e10
at N = 200, and OSQP, Clarabel and SCS then return wrong inputs while reporting
success; none of the three formulations here is that one.

A solve whose own status is not "solved" (not only ``is_success()``, which is
true for OSQP's SOLVED_INACCURATE and Clarabel's AlmostSolved) is rejected, and
the controller (:mod:`acrobot_drake.controllers.mpc`) applies its own fallback for that step.
"""

from __future__ import annotations

from acrobot_drake.design import Design
from acrobot_drake.qp.active_set import ActiveSetMpcProblem
from acrobot_drake.qp.reference import ReferenceMpcProblem
from acrobot_drake.qp.sparse import MpcProblem, NaiveMpcProblem, solve_status_ok

#: The formulations :func:`make_mpc_problem` builds, by name.
FORMULATIONS: tuple[str, ...] = ("active_set", "sparse", "naive")

__all__ = [
    "FORMULATIONS",
    "ActiveSetMpcProblem",
    "MpcProblem",
    "NaiveMpcProblem",
    "ReferenceMpcProblem",
    "make_mpc_problem",
    "solve_status_ok",
]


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
