"""``mpc``: linear MPC as a LeafSystem solving a MathematicalProgram every control step.

The QP (public order, x in rad and rad/s, u in N*m)::

    minimise   sum_{k=1}^{N-1} x_k^T Q x_k + x_N^T P x_N + sum_{k=0}^{N-1} R u_k^2
    subject to x_{k+1} = Ad x_k + Bd u_k,  x_0 = the measured state,  |u_k| <= torque_limit

with P the DARE solution (``terminal_cost: dare``) or Q (``none``). Its three
formulations live in :mod:`acrobot_drake.qp`; the controller applies the first
input of each solution. The active-set formulation's warm start (the previous
step's working set) is discrete state of this system, so every run from a fresh
Context starts cold.

Fallback policy: when a solve fails (the solver's own status is not "solved"),
the step applies the saturated LQR of the same design and raises ``fallback``.
"""

import dataclasses

import numpy as np

from acrobot_drake.checks import ScenarioError, check_choice, check_int
from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step
from acrobot_drake.design import Design
from acrobot_drake.qp import FORMULATIONS, ActiveSetMpcProblem, make_mpc_problem

#: Terminal costs the MathematicalProgram MPC accepts.
TERMINAL_COSTS: tuple[str, ...] = ("dare", "none")
#: Solvers the sparse formulations can be pinned to.
SOLVERS: tuple[str, ...] = ("clarabel", "osqp", "scs")


@dataclasses.dataclass
class MpcConfig:
    """The MathematicalProgram MPC: one QP, three exact formulations.

    Attributes:
        horizon: prediction horizon N, in control steps (N * dt seconds).
        terminal_cost: ``"dare"`` weights x_N by the discrete Riccati solution S
            (then, with no active constraint, MPC equals the LQR exactly);
            ``"none"`` leaves x_N unweighted beyond Q.
        solver: the QP solver of the ``sparse`` and ``naive`` formulations,
            pinned explicitly (never ``Solve()``'s choice).
        formulation: ``"active_set"`` (pre-stabilised variables, an active set
            of equality-constrained programs; needs terminal_cost ``"dare"``),
            ``"sparse"`` ((x, u) program built once) or ``"naive"`` (rebuilt
            every step). All three solve the same QP; see :mod:`acrobot_drake.qp`.
    """

    horizon: int = 200
    terminal_cost: str = "dare"
    solver: str = "clarabel"
    formulation: str = "active_set"


class MpcController(DiscreteController):
    """The MathematicalProgram MPC; applies the first input of each solution.

    Ports as every :class:`~acrobot_drake.controllers.base.DiscreteController`.
    State besides the held outputs: the working set of the last solve (N,),
    each step's sign in {-1, 0, +1} (held at -limit, free, held at +limit),
    the warm start of the active-set formulation.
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
            design: the linear model, weights, DLQR and torque limit.
            dt: control period, s.
            horizon, terminal_cost, solver, formulation: as :class:`MpcConfig`.
            problem: a ready-made formulation to use instead (anything with
                ``solve(x0) -> U | None``), e.g. the tight-tolerance reference.
        """
        super().__init__(dt=dt)
        if problem is None:
            problem = make_mpc_problem(
                design=design, horizon=horizon, terminal_cost=terminal_cost, solver=solver, formulation=formulation
            )
        self._problem = problem
        self._design = design
        self._warm = isinstance(problem, ActiveSetMpcProblem)
        if self._warm:
            self._working_index = self.DeclareDiscreteState(problem.horizon)

    @property
    def problem(self):
        return self._problem

    @property
    def design(self) -> Design:
        return self._design

    def _compute(self, context, x, discrete_state) -> Step:
        if self._warm:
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
    if config.formulation == "active_set" and config.terminal_cost != "dare":
        raise ScenarioError(
            f"{label}.formulation 'active_set' needs {label}.terminal_cost 'dare' (its cost identity uses the DARE "
            f"solution), got {config.terminal_cost!r}; use formulation 'sparse'"
        )


def _describe(config: MpcConfig, *, design: Design, scenario) -> str:
    solver = f" (solver {config.solver})" if config.formulation != "active_set" else ""
    return (
        f"horizon {config.horizon}, terminal cost {config.terminal_cost}, formulation {config.formulation}"
        f"{solver}, |u| <= torque limit as a constraint."
    )


def _memory_bytes(config: MpcConfig, *, scenario) -> float:
    # The active set's dense L (N, N) and F (N, 4); the sparse program holds
    # O(N) bindings. 8 bytes a float.
    N = config.horizon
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
    description="MathematicalProgram MPC: DARE terminal cost, |u| <= torque limit as a constraint, exact active-set "
    "solve in pre-stabilised variables (or the sparse (x, u) program: formulation)",
    validate=_validate,
    describe=_describe,
    color="tab:orange",
    linestyle="--",
    memory_bytes=_memory_bytes,
    invariant_set=_invariant_set,
)
