"""``mpc``: linear MPC as a LeafSystem solving a MathematicalProgram every control step.

The QP (public order, x in rad and rad/s, u in N*m)::

    minimise   sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T P x_N + sum_{k=0}^{N-1} R u_k^2
    subject to x_{k+1} = Ad x_k + Bd u_k,  x_0 = the measured state,  |u_k| <= torque_limit

with P the DARE solution (``terminal_cost: dare``) or Q (``none``). Its four
formulations live in :mod:`acrobot_drake.qp`; the controller applies the first
input of each solution. The ``exact`` (default) and ``active_set`` formulations'
warm start (the previous step's working set) is discrete state of this system,
so every run from a fresh Context starts cold.

Fallback policy: when a solve fails (``exact``: no plan passed the KKT
certificate; the others: the solver's own status is not "solved"), the step
applies the saturated LQR of the same design and raises ``fallback`` (logged
and counted in the metrics); an uncertified plan is never applied.
"""

import dataclasses

import numpy as np

from acrobot_drake.checks import ScenarioError, check_choice, check_int
from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step
from acrobot_drake.design import Design
from acrobot_drake.qp import FORMULATIONS, ActiveSetMpcProblem, ExactMpcQp, make_mpc_problem

#: Terminal costs the MathematicalProgram MPC accepts.
TERMINAL_COSTS: tuple[str, ...] = ("dare", "none")
#: Solvers the sparse formulations can be pinned to.
SOLVERS: tuple[str, ...] = ("clarabel", "osqp", "scs")


@dataclasses.dataclass
class MpcConfig:
    """The MathematicalProgram MPC: one QP, four formulations.

    Attributes:
        horizon: prediction horizon N, in control steps (N * dt seconds).
        terminal_cost: ``"dare"`` weights x_N by the discrete Riccati solution S
            (then, with no active constraint, MPC equals the LQR exactly);
            ``"none"`` leaves x_N unweighted beyond Q.
        solver: the QP solver of the ``sparse`` and ``naive`` formulations,
            pinned explicitly (never ``Solve()``'s choice).
        formulation: ``"exact"`` (the default: working sets solved by a
            Riccati recursion over the free inputs, every plan certified by the
            full QP's KKT conditions, no fallback on any benchmark state at
            N = 200; data read from the sparse program; needs terminal_cost
            ``"dare"``), ``"active_set"`` (the previous default: an active set of
            Drake equality-constrained programs, a Clarabel safeguard where it
            gives up; needs ``"dare"``), ``"sparse"`` ((x, u) program built once)
            or ``"naive"`` (rebuilt every step). All solve the same QP; see
            :mod:`acrobot_drake.qp` and docs/benchmark.md.
    """

    horizon: int = 200
    terminal_cost: str = "dare"
    solver: str = "clarabel"
    formulation: str = "exact"


class MpcController(DiscreteController):
    """The MathematicalProgram MPC; applies the first input of each solution.

    Ports as every :class:`~acrobot_drake.controllers.base.DiscreteController`.
    State besides the held outputs (``exact`` and ``active_set`` only): the
    working set of the last solve (N,), each step's sign in {-1, 0, +1} (held
    at -limit, free, held at +limit), the next step's warm start.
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
        formulation: str = "exact",
        problem=None,
    ):
        """
        Args:
            design: the linear model, weights, DLQR and torque limit.
            dt: control period, s.
            horizon, terminal_cost, solver, formulation: as :class:`MpcConfig`.
            problem: a ready-made formulation to use instead (an
                :class:`~acrobot_drake.qp.ExactMpcQp`, an
                :class:`~acrobot_drake.qp.ActiveSetMpcProblem`, or anything with
                ``solve(x0) -> U | None``, e.g. the tight-tolerance reference).
        """
        super().__init__(dt=dt)
        if problem is None:
            problem = make_mpc_problem(
                design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver, formulation=formulation
            )
        self._problem = problem
        self._design = design
        self._exact = isinstance(problem, ExactMpcQp)
        self._warm = self._exact or isinstance(problem, ActiveSetMpcProblem)
        if self._warm:
            self._working_index = self.DeclareDiscreteState(problem.horizon)

    @property
    def problem(self):
        return self._problem

    @property
    def design(self) -> Design:
        return self._design

    def _compute(self, context, x, discrete_state) -> Step:
        if self._exact:
            signs = context.get_discrete_state(self._working_index).get_value()
            U, working, info = self._problem.solve(x, signs.astype(np.int8))
            # On a fallback the solver returns an empty working set: the next step starts cold.
            discrete_state.get_mutable_vector(self._working_index).SetFromVector(working.astype(float))
            if info.fallback:
                U = None
        elif self._warm:
            signs = context.get_discrete_state(self._working_index).get_value()
            working = {int(i): float(signs[i]) for i in np.flatnonzero(signs)}
            U = self._problem.solve(x, working)
            stored = np.zeros(self._problem.horizon)
            for i, s in self._problem.last_working.items():
                stored[i] = s
            discrete_state.get_mutable_vector(self._working_index).SetFromVector(stored)
        else:
            U = self._problem.solve(x)
        if U is None:
            return Step(self._design.saturated_lqr(x), fallback=True)
        # An interior-point solution may sit a hair (~1e-9 N*m) outside its
        # bounds; the applied torque never does.
        limit = self._design.torque_limit
        return Step(float(np.clip(U[0], -limit, limit)))


def _build(config: MpcConfig, *, design: Design, scenario) -> MpcController:
    return MpcController(
        design=design,
        dt=scenario.dt,
        horizon=config.horizon,
        terminal_cost=config.terminal_cost,
        solver=config.solver,
        formulation=config.formulation,
    )


def _validate(config: MpcConfig, *, scenario, label: str) -> None:
    check_int(config.horizon, f"{label}.horizon", minimum=1)
    check_choice(config.terminal_cost, f"{label}.terminal_cost", TERMINAL_COSTS)
    check_choice(config.solver, f"{label}.solver", SOLVERS)
    check_choice(config.formulation, f"{label}.formulation", FORMULATIONS)
    if config.formulation in ("exact", "active_set") and config.terminal_cost != "dare":
        raise ScenarioError(
            f"{label}.formulation {config.formulation!r} needs {label}.terminal_cost 'dare' (its cost identity "
            f"uses the DARE solution), got {config.terminal_cost!r}; use formulation 'sparse'"
        )


def _describe(config: MpcConfig, *, design: Design, scenario) -> str:
    solver = f" (solver {config.solver})" if config.formulation in ("sparse", "naive") else ""
    return (
        f"horizon {config.horizon}, terminal cost {config.terminal_cost}, formulation {config.formulation}"
        f"{solver}, |u| <= torque limit as a constraint."
    )


def _memory_bytes(config: MpcConfig, *, scenario) -> float:
    # The active set's dense L (N, N) and F (N, 4); the exact solver's condensed
    # L (N, N, built if its DAQP stage runs), its O(N) recursion arrays and its
    # int8 history of working sets ((2 N + 10) x N); the sparse program holds
    # O(N) bindings (the exact one also builds it, to read its data). 8 bytes a float.
    N = config.horizon
    if config.formulation == "exact":
        return 8.0 * (N * N + 40 * N) + 2.0 * N * N + 8.0 * 100 * N
    return 8.0 * (N * N + 4 * N) if config.formulation == "active_set" else 8.0 * 100 * N


def _invariant_set(config: MpcConfig, *, design: Design, scenario):
    """The clipped LQR's certified set, when the MPC's terminal cost is the DARE's S.

    The certificate's V is x^T S x and its level keeps |K x| <= limit. From any
    x in the set the LQR plan on the MPC's linear model keeps x^T S x
    non-increasing (S - (A - B K)^T S (A - B K) = Q + K^T R K >= 0), so no input
    of that plan reaches the limit: it is feasible, and with the DARE terminal
    cost it is the unconstrained optimum, so it is the MPC's plan and the MPC
    applies u = -K x, the clipped LQR's torque. Inside the set the two closed
    loops are one, and the set is invariant for the MPC as for the clipped LQR.
    """
    if config.terminal_cost != "dare":
        return None
    from acrobot_drake.controllers.lqr import certified_set

    return certified_set(config, design=design, scenario=scenario)


KIND = ControllerKind(
    name="mpc",
    config=MpcConfig,
    build=_build,
    description="MathematicalProgram MPC: DARE terminal cost, |u| <= torque limit as a constraint, exact solve "
    "certified by the KKT conditions (Riccati recursion over the free inputs; or active_set, sparse: formulation)",
    validate=_validate,
    describe=_describe,
    color="tab:orange",
    linestyle="--",
    memory_bytes=_memory_bytes,
    invariant_set=_invariant_set,
)
