"""``nmpc``: the real-time-iteration nonlinear MPC (:mod:`acrobot_drake.nmpc.rti`) as a controller.

Every control step runs one Gauss-Newton SQP iteration of the NLP (public order, x in rad and
rad/s, u in N*m)::

    minimise   sum_{k<N} w_k (x_k^T Q x_k + R u_k^2) + x_N^T P x_N
    subject to x_0 = the measured state,  x_{k+1} = RK4(x_k, u_k, Delta_k),  |u_k| <= torque_limit

on the grid Delta_0 = dt, Delta_k = h (k >= 1), with the scenario's Q, R (per dt) and torque
limit, the URDF plant's analytic model, and P the DARE of the RK4 model at step h (times
``terminal_scale``); docs/nmpc.md has the formulation. Two options, both off by default
(measured in docs/nmpc.md: neither enlarged the region on the default slice at 3 N*m): the plan's
input weight ``r_scale * R`` (the cost metric keeps R) and ``sqp_iterations`` > 1 per step.
The QP is a Drake MathematicalProgram built once and updated, solved by DAQP on its data and
accepted only with a KKT certificate.

**Memory in the Context.** What the RTI carries from one step to the next, the shifted plan
(X (N + 1, 4), U (N,)) and the QP's multipliers (N,) (their signs are the working set), is one
discrete-state vector of this system (:meth:`~acrobot_drake.nmpc.rti.RtiMemory.to_vector`),
next to a flag saying whether it holds a plan yet (a fresh Context starts cold, from a
clipped-LQR rollout) and the counters below. The RtiNmpc object holds only constants and
scratch that every step overwrites, so one diagram run from a fresh Context gives the same
bits.

**Fallback policy.** A plan whose linear predictions drifted from the model (a defect above
:data:`~acrobot_drake.nmpc.rti.DEFECT_LIMIT`) has its tail re-simulated before it is linearised;
that is part of an ordinary step, not a fallback. A step whose linearisation, recursion or plan
is not finite, or whose QP answer has no KKT certificate, never reaches Drake: the RTI resets
its plan to a clipped-LQR rollout and retries once. Such a step raises ``fallback`` and counts one reset; if the retry
fails too, the step applies the scenario's clipped LQR, ``clip(-K x)``.

**Angles.** The measured angles are wrapped to [-pi, pi]; before each step the plan is moved
by whole turns onto the measurement's branch (:func:`on_branch_of`).

Logged besides the common signals (``logged_outputs``): ``rti`` = [QP iterations of the step,
resets so far], columns ``rti_qp_iterations``, ``rti_resets``.

A scenario without a torque limit (``.inf``) runs the NMPC with the bound ``UNLIMITED_BOUND``,
which no plan of this acrobot comes near, so the constraint is never active.
"""

import dataclasses
import math

import numpy as np

from acrobot_drake.checks import ScenarioError, check_bool, check_int, check_positive
from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step
from acrobot_drake.design import Design
from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.nmpc.rti import RtiMemory, RtiNmpc
from acrobot_drake.state import ANGLE_INDICES

#: |u| bound, N*m, the RTI plans with when the scenario has no torque limit (the RTI's QP needs
#: finite bounds): ~10^5 times the torques balancing takes, never active.
UNLIMITED_BOUND = 1e6
#: The largest horizon accepted (intervals): the condensed QP is dense, N x N.
MAX_HORIZON = 400
#: The most SQP iterations per control step accepted (each costs about one RTI step of CPU).
MAX_SQP_ITERATIONS = 5


@dataclasses.dataclass
class NmpcConfig:
    """The real-time-iteration NMPC (Q, R, dt and the torque limit are the scenario's).

    Attributes:
        horizon: N, the number of shooting intervals (>= 2); the plan spans dt + (N - 1) h s.
        h: s, the length of every interval after the first (which is the control period dt);
            h >= dt.
        terminal_scale: P is this times the DARE solution of the RK4 model at step h (> 0;
            1 keeps the DARE itself).
        r_scale: the NMPC plans with the input weight r_scale * R (> 0), R the scenario's; the
            terminal DARE uses the same weight. A design choice of this controller: the cost
            metric every controller is scored with keeps the scenario's R.
        sqp_iterations: Gauss-Newton SQP iterations per control step (1..MAX_SQP_ITERATIONS;
            1 is the real-time iteration).
        delay_compensation: for a loop with a one-period computation delay (the scenario's
            ``computation_delay``), where the torque computed at t_k acts on [t_{k+1}, t_{k+2}):
            each step first predicts x(t_{k+1}) from the measurement with the model under the
            torque it computed the step before (the one acting now), and plans from there. Wrong
            for a loop without the delay; off by default.
    """

    horizon: int = 50
    h: float = 0.02
    terminal_scale: float = 1.0
    r_scale: float = 1.0
    sqp_iterations: int = 1
    delay_compensation: bool = False


def make_rti(config: NmpcConfig, *, design: Design, dt: float, model: AcrobotModel | None = None) -> RtiNmpc:
    """The RTI core of a config on a scenario's design: its Q, R (times ``r_scale``) and torque limit
    (``UNLIMITED_BOUND`` for none), control period dt (s), the model (default: from the URDF plant)."""
    limit = design.torque_limit if math.isfinite(design.torque_limit) else UNLIMITED_BOUND
    return RtiNmpc(
        model=model if model is not None else AcrobotModel.from_plant(),
        Q=design.Q,
        R=config.r_scale * float(design.R[0, 0]),
        torque_limit=limit,
        dt=dt,
        h=config.h,
        horizon=config.horizon,
        terminal_scale=config.terminal_scale,
        sqp_iterations=config.sqp_iterations,
    )


class NmpcController(DiscreteController):
    """The RTI NMPC; applies the first input of each SQP iteration's plan.

    Ports as every :class:`~acrobot_drake.controllers.base.DiscreteController`, plus the
    output ``rti`` (2): [QP iterations of the last step, resets so far].
    State besides the held outputs: the RTI memory ((N + 1) * 4 + 2 N: plan and multipliers),
    ``started`` (1: 0 until the first step wrote a plan) and the ``rti`` counters.
    """

    solves_optimisation = True
    logged_outputs = (("rti", ("rti_qp_iterations", "rti_resets")),)

    def __init__(self, *, design: Design, dt: float, config: NmpcConfig, model: AcrobotModel | None = None):
        """
        Args:
            design: the scenario's weights Q, R, its DLQR (the fallback) and torque limit.
            dt: control period, s (<= config.h).
            config: horizon, h and terminal scale.
            model: the analytic model (default: from the URDF plant).
        """
        super().__init__(dt=dt)
        self._design = design
        self._delay_compensation = bool(config.delay_compensation)
        self._rti = make_rti(config, design=design, dt=dt, model=model)
        N = self._rti.N
        self._memory_index = self.DeclareDiscreteState((N + 1) * 4 + 2 * N)
        self._started_index = self.DeclareDiscreteState(1)
        self._stats_index = self.DeclareDiscreteState(2)
        self.DeclareStateOutputPort("rti", self._stats_index)

    @property
    def rti(self) -> RtiNmpc:
        """The RTI core (constants only; its memory lives in the Context)."""
        return self._rti

    def memory(self, context) -> RtiMemory | None:
        """The RTI memory held in ``context`` (this system's), or None before the first step."""
        if context.get_discrete_state(self._started_index).get_value()[0] == 0.0:
            return None
        return RtiMemory.from_vector(context.get_discrete_state(self._memory_index).get_value(), self._rti.N)

    def advance(self, x: np.ndarray, memory: RtiMemory | None, u_previous: float = 0.0) -> tuple[Step, RtiMemory, dict]:
        """One control step on plain data, exactly as the update computes it (the benchmark
        replays a closed-loop run with it).

        Args:
            x: (4,) public state, rad and rad/s. memory: the previous step's, or None (cold).
            u_previous: N*m, the torque this controller computed at the previous step (0 before
                the first); used only with ``delay_compensation``.

        Returns:
            (the step, the next memory, the RTI's info dict).
        """
        if self._delay_compensation and np.all(np.isfinite(x)):
            # The torque computed last step acts over the coming period: plan from where it
            # takes the acrobot (angles wrapped again, as measured ones are).
            x = self._rti.model.rk4_step(np.asarray(x, dtype=float), float(u_previous), self._rti.dt)
            for i in ANGLE_INDICES:
                if abs(x[i]) > np.pi:
                    x[i] = (x[i] + np.pi) % (2.0 * np.pi) - np.pi
        u, memory, info = self._rti.step(x, on_branch_of(memory, x))
        if info["fallback"]:
            # The retry failed too (or x is not finite): the scenario's clipped LQR.
            return Step(self._design.saturated_lqr(x) if np.all(np.isfinite(x)) else 0.0, fallback=True), memory, info
        return Step(u, fallback=bool(info["reset"])), memory, info

    def _compute(self, context, x, discrete_state) -> Step:
        u_previous = context.get_discrete_state(self._u_index).get_value()[0]
        step, memory, info = self.advance(x, self.memory(context), u_previous)
        discrete_state.get_mutable_vector(self._memory_index).SetFromVector(memory.to_vector())
        discrete_state.get_mutable_vector(self._started_index).SetAtIndex(0, 1.0)
        resets = context.get_discrete_state(self._stats_index).get_value()[1] + (1.0 if info["reset"] else 0.0)
        stats = discrete_state.get_mutable_vector(self._stats_index)
        stats.SetAtIndex(0, float(info.get("qp_iterations", 0)))
        stats.SetAtIndex(1, resets)
        return step


def on_branch_of(memory: RtiMemory | None, x: np.ndarray) -> RtiMemory | None:
    """The plan with its angles moved by whole turns so that its node 0 lies within pi of x's.

    The controller sees angles wrapped to [-pi, pi]; a plan predicted across the wrap (q1 going
    past pi) would otherwise start 2 pi away from the measured state. The Jacobians there are
    the same (the dynamics are 2 pi periodic in the angles) but the linearisation's affine term
    is off by (I - A_k) 2 pi. Each angle column is moved by the same 2 pi k, so the plan's
    dynamics are unchanged; its cost then aims at the upright of x's branch, as the
    measurement does. (This keeps the model consistent; it does not make a swing through pi
    recoverable: docs/nmpc.md.)

    Args:
        memory: the RTI memory (None passes through). x: (4,) the measured public state.
    """
    if memory is None or not np.all(np.isfinite(x)):
        return memory
    turns = np.round((x[list(ANGLE_INDICES)] - memory.X[0, list(ANGLE_INDICES)]) / (2.0 * np.pi))
    if not np.any(turns):
        return memory
    X = memory.X.copy()
    X[:, list(ANGLE_INDICES)] += 2.0 * np.pi * turns
    return RtiMemory(X=X, U=memory.U, lam=memory.lam)


def _build(config: NmpcConfig, *, design: Design, scenario) -> NmpcController:
    return NmpcController(design=design, dt=scenario.dt, config=config)


def _validate(config: NmpcConfig, *, scenario, label: str) -> None:
    check_int(config.horizon, f"{label}.horizon", minimum=2, maximum=MAX_HORIZON)
    check_positive(config.h, f"{label}.h")
    check_positive(config.terminal_scale, f"{label}.terminal_scale")
    check_positive(config.r_scale, f"{label}.r_scale")
    check_int(config.sqp_iterations, f"{label}.sqp_iterations", minimum=1, maximum=MAX_SQP_ITERATIONS)
    check_bool(config.delay_compensation, f"{label}.delay_compensation")
    if config.h < scenario.dt:
        raise ScenarioError(
            f"{label}.h ({config.h!r} s) must be at least the control period dt ({scenario.dt!r} s): the first "
            "interval is dt, the others h, and the plan is shifted by dt into them"
        )


def _describe(config: NmpcConfig, *, design: Design, scenario) -> str:
    span = scenario.dt + (config.horizon - 1) * config.h
    limit = (
        f"|u| <= {design.torque_limit:g} N*m as a constraint"
        if math.isfinite(design.torque_limit)
        else f"no torque limit (bound {UNLIMITED_BOUND:g} N*m, never active)"
    )
    scale = "" if config.terminal_scale == 1.0 else f" x {config.terminal_scale:g}"
    weight = "" if config.r_scale == 1.0 else f", input weight {config.r_scale:g} R"
    iterations = "one SQP step" if config.sqp_iterations == 1 else f"{config.sqp_iterations} SQP steps"
    if config.delay_compensation:
        iterations = "planned from the state one period ahead (delay compensation), " + iterations
    return (
        f"RTI NMPC: {config.horizon} RK4 intervals (dt, then h = {config.h:g} s; {span:g} s), DARE terminal cost"
        f"{scale}{weight}, {limit}; {iterations} per period, QP by DAQP with a KKT certificate; fallback: reset to "
        "a clipped-LQR plan."
    )


def _memory_bytes(config: NmpcConfig, *, scenario) -> float:
    # The condensing map Z (N + 1, 5, N + 1), L and the program's dense rows (N, N) twice, and
    # O(N) per-node blocks (Jacobians, Riccati terms: ~100 floats a node). 8 bytes a float.
    N = config.horizon
    return 8.0 * (5 * (N + 1) ** 2 + 2 * N * N + 100 * N)


KIND = ControllerKind(
    name="nmpc",
    config=NmpcConfig,
    build=_build,
    description="nonlinear MPC by real-time iteration: one SQP step per period on the URDF plant's RK4 model, "
    "|u| <= torque limit as a constraint, pre-stabilised QP solved exactly (DAQP + KKT certificate)",
    validate=_validate,
    describe=_describe,
    color="black",
    linestyle="-",
    memory_bytes=_memory_bytes,
)
