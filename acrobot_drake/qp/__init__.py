"""Linear MPC as a LeafSystem solving a MathematicalProgram every control step.

The QP over the horizon N (public order, x in rad and rad/s, u in N*m)::

    minimise   sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T P x_N + sum_{k=0}^{N-1} R u_k^2
    subject to x_{k+1} = Ad x_k + Bd u_k,  k = 0 .. N-1,  x_0 = the measured state
               |u_k| <= torque_limit

with P the DARE solution S (``terminal_cost="dare"``) or Q (``"none"``, so x_N is
weighted like every other stage). Four formulations of this one QP:

``exact`` (the default, :class:`ExactMpcQp`)
    Exact at every state, certified: per working set a Riccati recursion over the
    free inputs (O(N), compiled with numba), a sequence of working-set guesses
    (LQR plan, primal-dual active set, saturated horizon, a switch search, DAQP as
    last proposer), and every returned plan checked against the full QP's KKT
    conditions; no certified plan means ``info.fallback`` (U is None). Built
    from the arrays read back out of the sparse :class:`MpcProblem`'s
    MathematicalProgram (:meth:`ExactMpcQp.from_program`), which stays the
    single source of the problem's data. Needs ``terminal_cost="dare"``.
``active_set`` (:class:`ActiveSetMpcProblem`, the previous default)
    Exact where it converges; see its docstring. Pre-stabilised condensed variables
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
from acrobot_drake.qp.exact import ExactMpcInfo, ExactMpcQp, qp_arrays_from_program
from acrobot_drake.qp.reference import ReferenceMpcProblem
from acrobot_drake.qp.sparse import MpcProblem, NaiveMpcProblem, solve_status_ok

#: The formulations :func:`make_mpc_problem` builds, by name.
FORMULATIONS: tuple[str, ...] = ("exact", "active_set", "sparse", "naive")

__all__ = [
    "FORMULATIONS",
    "ActiveSetMpcProblem",
    "ExactMpcInfo",
    "ExactMpcQp",
    "MpcProblem",
    "NaiveMpcProblem",
    "ReferenceMpcProblem",
    "make_mpc_problem",
    "solve_status_ok",
]


def make_mpc_problem(*, design: Design, horizon: int, terminal_cost: str, solver: str, formulation: str):
    """Builds the named formulation of the MPC QP.

    ``exact`` returns an :class:`ExactMpcQp` (``solve(x0, warm) -> (U | None, working, info)``, the working set
    the caller's to keep); the others have ``solve(x0) -> U | None`` (``active_set`` also takes a warm working
    set).

    Raises:
        ValueError: unknown formulation, or ``exact`` / ``active_set`` without the DARE
            terminal cost their reformulation rests on.
    """
    if formulation in ("exact", "active_set") and terminal_cost != "dare":
        raise ValueError(
            f"mpc.formulation {formulation!r} needs mpc.terminal_cost 'dare' (its cost identity uses the DARE "
            f"solution), got {terminal_cost!r}; use formulation 'sparse'"
        )
    if formulation == "exact":
        # The program is the single source of the QP's data. With N = 1 it has no constraint that holds Ad
        # (the only one, x_1 - Bd u_0 = Ad x_0, carries it in its per-solve bounds), so the arrays are read
        # from the same program at N = 2, which has the same Ad, Bd, Q, R, S and limit.
        if horizon >= 2:
            return ExactMpcQp.from_program(MpcProblem(design=design, horizon=horizon, terminal_cost="dare"))
        data = qp_arrays_from_program(MpcProblem(design=design, horizon=2, terminal_cost="dare"))
        return ExactMpcQp(**{**data, "horizon": int(horizon)})
    if formulation == "active_set":
        return ActiveSetMpcProblem(design=design, horizon=horizon)
    if formulation == "sparse":
        return MpcProblem(design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver)
    if formulation == "naive":
        return NaiveMpcProblem(design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver)
    raise ValueError(f"mpc.formulation must be one of {', '.join(FORMULATIONS)}, got {formulation!r}")
