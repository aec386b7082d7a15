"""``swingup``: swing-up from hanging, handed off to a balancing controller only inside a proven set.

One system with the usual ports (:class:`~acrobot_drake.controllers.base.DiscreteController`).
At every sample t_k, with x_k the (wrapped) public state it receives and mode_k in {0, 1}
(0 swing-up, 1 balance; a fresh Context starts at 0):

    mode 0 and x_k^T S x_k <= rho                 -> mode 1 (the hand-off)
    mode 1 and x_k^T S x_k >  exit_factor * rho   -> mode 0 (the exit rule)
    mode 0: u = the swing-up policy (:class:`acrobot_drake.swingup.law.SwingUpPolicy`): the swing-up
            law (:class:`acrobot_drake.swingup.SpongSwingUp`, energy shaping with collocated PFL on
            the URDF's parameters, the config's gains, clipped to the scenario's torque limit) with
            its energy target adapted from observed passes near the upright, or, while
            x_k^T S x_k <= capture_factor * rho, the capture (``capture: nmpc``, the default: the RTI
            NMPC of the ``nmpc`` kind's defaults, its plan kept in this system's Context and started
            cold at each entry into the capture's set; ``capture: lqr``: the clipped LQR). The capture
            is uncertified: it only steers toward the hand-off set and is not the hand-off
    mode 1: u = the target's law (``lqr``: clip(-K x); ``mpc``: the MPC QP's first input)

The mode is discrete state, held and logged as the signal ``mode`` (CSV column ``mode``):
row k is the mode in which u_k was computed.

**The hand-off set** Omega = {x : x^T S x <= rho} is the set the target kind states as proven
invariant for it (``ControllerKind.invariant_set``): for both targets the SOS certificate of the
clipped LQR (:func:`acrobot_drake.roa.certify`, candidate ``dare``: P = S, the DARE solution of
the scenario's design) at the scenario's torque limit, computed once when the controller is
built (SCS, seconds; memoised in-process), never per step. rho = min(rho_sos, rho_limit), where
rho_limit = limit^2 / (K S^-1 K^T) is the largest level on which |K x| <= limit.

- ``lqr``: inside Omega the clipped LQR never saturates, so it is the linear loop
  u = -K x whose Lyapunov function V = x^T S x the SOS programme certifies to decrease on
  {V < rho_sos}: Omega is invariant for the clipped LQR at this limit.
- ``mpc``: the same set, by this argument. The MPC (the scenario's ``mpc`` kind defaults:
  :class:`~acrobot_drake.controllers.mpc.MpcConfig`'s horizon N, terminal cost ``dare``, the
  ``exact`` formulation, whose plans are certified by the QP's KKT conditions) minimises
  J(U) = sum_{k<N} (x_k^T Q x_k + R u_k^2) + x_N^T S x_N over the linear model
  x_{k+1} = Ad x_k + Bd u_k subject to |u_k| <= limit. (1) Without the constraint its unique
  minimiser is the LQR plan u_k = -K x_k, x_{k+1} = (Ad - Bd K) x_k: with v_k = u_k + K x_k the
  DARE gives J = x_0^T S x_0 + (R + Bd^T S Bd) sum v_k^2 for every U (completing the square),
  minimal exactly at v = 0. (2) Along that plan the DARE, S = Q + K^T R K + (Ad - Bd K)^T S
  (Ad - Bd K), gives x_{k+1}^T S x_{k+1} = x_k^T S x_k - x_k^T (Q + K^T R K) x_k <= x_k^T S x_k:
  every planned state of a plan starting in Omega stays in Omega. (3) On Omega,
  |K x| <= sqrt(rho K S^-1 K^T) <= sqrt(rho_limit K S^-1 K^T) = limit, so every planned input
  satisfies the constraint. (4) A minimiser of the unconstrained problem that is feasible is the
  constrained problem's minimiser, unique since J is strictly convex in U (R > 0). So at every
  x in Omega the MPC applies u = -K x, the same torque as the clipped LQR, whatever N. Two
  feedback laws equal on Omega give the same closed-loop trajectory for as long as it stays in
  Omega, and the clipped LQR's stays (above): Omega is invariant for the MPC too, with the same
  caveats as the LQR's certificate (a degree-3 Taylor model of the dynamics, and the continuous
  loop u = -K x(t) where the project's loop holds u for dt: validated by simulation,
  :func:`acrobot_drake.roa.validate_boundary`, not certified). The exact solve applies only a
  KKT-certified optimum (on Omega: its working set is empty, the first input -K x); a solve
  without a certificate applies the clipped LQR and raises ``fallback``. The MPC's working set
  is discrete state (reset to empty on every swing-up step, so each hand-off starts cold).
- ``nmpc`` is refused: no set is proven invariant for it (its kind states none: its prediction
  model is the nonlinear RK4 model and its terminal weight the DARE of that model at step h, so
  the argument above does not carry over).

The kind states the same set as its own ``invariant_set``: a state in Omega at a sample puts
the controller in balance mode (entering switches; leaving needs more than exit_factor * rho
>= rho), where the target's law keeps it in Omega.

**The exit rule is not certified.** Balance mode is left for swing-up only once x^T S x exceeds
``exit_factor * rho`` (hysteresis, so a sampled step just across the boundary of Omega does not
chatter). Between rho and exit_factor * rho the target's law runs outside any proven set; it
may or may not recover there, and from beyond exit_factor * rho the swing-up law takes over again
(nothing proves that it swings up again either). Undisturbed, a state handed off inside Omega
stays in it, so the exit rule matters only under disturbances, noise or model error.

With encoders and the Kalman filter, the controller's x is the estimate, so the hand-off is
inside Omega for the estimate, not necessarily for the true state (the filter is designed at
the upright: far from it the estimate is not trustworthy; docs/swingup.md).
"""

import dataclasses
import math

import numpy as np

from acrobot_drake.checks import ScenarioError, check_choice, check_positive
from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step
from acrobot_drake.controllers.mpc import MpcConfig
from acrobot_drake.controllers.nmpc import NmpcConfig, make_rti, on_branch_of
from acrobot_drake.design import Design
from acrobot_drake.nmpc.rti import RtiMemory, RtiNmpc
from acrobot_drake.qp import ExactMpcQp, make_mpc_problem
from acrobot_drake.swingup.law import (
    ADAPTER_MEMORY_SIZE,
    SHIPPED_ADAPTER,
    SHIPPED_CAPTURE,
    SHIPPED_CAPTURE_FACTOR,
    SHIPPED_GAINS,
    SpongSwingUp,
    SwingUpGains,
    SwingUpPolicy,
    TopEnergyAdapter,
)

#: Balancing controllers the swing-up hands off to (each with a set proven invariant for it).
TARGETS: tuple[str, ...] = ("lqr", "mpc")
#: The laws the capture can run (SwingUpConfig.capture).
CAPTURES: tuple[str, ...] = ("nmpc", "lqr")
#: Modes, the values of the logged ``mode`` signal.
SWING_UP, BALANCE = 0.0, 1.0


@dataclasses.dataclass
class SwingUpConfig:
    """The swing-up law's gains (defaults: the shipped gains, searched at 5 N*m), the balancing
    controller it hands off to and the exit rule. Q, R, dt and the torque limit are the scenario's.

    Attributes:
        energy_gain: k_e, N*m per (J * rad/s) of E~ * q2dot (energy pumping through the torque).
        energy_sine_gain: k_s, rad/s^2 per J of E~ * sin q1 (energy regulation through the elbow).
        energy_sine_limit: a_max, rad/s^2, the clip of k_s E~ sin q1 (``.inf``: none).
        kp: PFL stiffness, 1/s^2 (desired q2ddot per rad of q2).
        kd: PFL damping, 1/s (desired q2ddot per rad/s of q2dot).
        top_kp: PFL stiffness at the upright, 1/s^2 (kp + (top_kp - kp) ((1 + cos q1) / 2)^top_power).
        top_power: how close to the upright top_kp applies (dimensionless, > 0).
        capture: the law run once x^T S x <= capture_factor * rho: ``nmpc`` (the RTI NMPC with the
            ``nmpc`` kind's defaults, on the URDF model; a failed QP applies the clipped LQR and is logged
            as a fallback) or ``lqr`` (the clipped LQR). It steers a near pass into the hand-off set, is
            not proven, and is not the hand-off (:class:`acrobot_drake.swingup.law.SwingUpPolicy`).
        capture_factor: the capture's set is {x^T S x <= capture_factor * rho} (dimensionless, >= 1;
            1: no capture).
        adapt_gain: the energy target's adaptation per observed pass near the upright (dimensionless;
            0: none; :class:`acrobot_drake.swingup.law.TopEnergyAdapter`).
        adapt_energy_gate: J, adapt_q2_gate: rad: passes count only with |E~| and |q2| below these.
        adapt_limit: |energy offset| <= this, J.
        target: the balancing controller, ``lqr`` (clipped LQR) or ``mpc`` (the MPC kind's
            defaults), run inside the hand-off set {x^T S x <= rho}.
        exit_factor: back to swing-up once x^T S x > exit_factor * rho (dimensionless, >= 1,
            ``.inf``: never); not certified.
    """

    energy_gain: float = SHIPPED_GAINS.energy_gain
    energy_sine_gain: float = SHIPPED_GAINS.energy_sine_gain
    energy_sine_limit: float = SHIPPED_GAINS.energy_sine_limit
    kp: float = SHIPPED_GAINS.kp
    kd: float = SHIPPED_GAINS.kd
    top_kp: float = SHIPPED_GAINS.top_kp
    top_power: float = SHIPPED_GAINS.top_power
    capture: str = SHIPPED_CAPTURE
    capture_factor: float = SHIPPED_CAPTURE_FACTOR
    adapt_gain: float = SHIPPED_ADAPTER["gain"]
    adapt_energy_gate: float = SHIPPED_ADAPTER["energy_gate"]
    adapt_q2_gate: float = SHIPPED_ADAPTER["q2_gate"]
    adapt_limit: float = SHIPPED_ADAPTER["limit"]
    target: str = "lqr"
    exit_factor: float = 4.0

    def gains(self, torque_limit: float) -> SwingUpGains:
        """The law's gains at a torque limit (N*m)."""
        return SwingUpGains(
            energy_gain=self.energy_gain,
            energy_sine_gain=self.energy_sine_gain,
            energy_sine_limit=self.energy_sine_limit,
            kp=self.kp,
            kd=self.kd,
            top_kp=self.top_kp,
            top_power=self.top_power,
            torque_limit=torque_limit,
        )

    def adapter(self, model) -> TopEnergyAdapter:
        """The energy adaptation on the law's model."""
        return TopEnergyAdapter(
            model=model,
            gain=self.adapt_gain,
            energy_gate=self.adapt_energy_gate,
            q2_gate=self.adapt_q2_gate,
            limit=self.adapt_limit,
        )


class SwingUpController(DiscreteController):
    """Swing-up law until the state is in the hand-off set, then the target's law (module docstring).

    Ports as every :class:`~acrobot_drake.controllers.base.DiscreteController`, plus the output
    ``mode`` (1): 0 swing-up, 1 balance, of the last update.
    State besides the held outputs: the mode (1), the energy adapter's memory (4, updated at every sample,
    :class:`~acrobot_drake.swingup.law.TopEnergyAdapter`), for ``mpc`` the working set of the last
    solve (N,), signs in {-1, 0, +1}, and for the NMPC capture its RTI memory ((N + 1) * 4 + 2 N: plan
    and multipliers) and a flag (1: 1 while the capture runs, 0 otherwise, so each entry starts cold).
    """

    logged_outputs = (("mode", ("mode",)),)

    def __init__(
        self,
        *,
        design: Design,
        dt: float,
        policy: SwingUpPolicy,
        P,
        rho: float,
        target: str,
        exit_factor: float,
        capture_rti: RtiNmpc | None = None,
    ):
        """
        Args:
            design: the scenario's linear model, DLQR and torque limit (the target's law).
            dt: control period, s.
            policy: the swing-up mode's law, adaptation and capture set (its torque limit is the scenario's).
            P: (4, 4) the hand-off set's form (S). rho: its level.
            target: ``lqr`` or ``mpc``. exit_factor: as :class:`SwingUpConfig`.
            capture_rti: the RTI NMPC that captures (None: the policy's clipped LQR captures).
        """
        super().__init__(dt=dt)
        if target not in TARGETS:
            raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
        self._design, self._policy, self._target = design, policy, target
        self._P, self._rho, self._exit = np.asarray(P, dtype=float), float(rho), float(exit_factor)
        self._mode_index = self.DeclareDiscreteState(1)
        self._adapter_index = self.DeclareDiscreteState(ADAPTER_MEMORY_SIZE)  # zeros: TopEnergyAdapter.initial()
        self.DeclareStateOutputPort("mode", self._mode_index)
        self._rti = capture_rti
        if capture_rti is not None:
            N = capture_rti.N
            self._capture_memory_index = self.DeclareDiscreteState((N + 1) * 4 + 2 * N)
            self._capturing_index = self.DeclareDiscreteState(1)
        self._problem = None
        if target == "mpc":
            defaults = MpcConfig()
            self._problem = make_mpc_problem(
                design=design,
                horizon=defaults.horizon,
                terminal_cost=defaults.terminal_cost,
                solver=defaults.solver,
                formulation=defaults.formulation,
            )
            self._exact = isinstance(self._problem, ExactMpcQp)
            self._working_index = self.DeclareDiscreteState(self._problem.horizon)
        self.solves_optimisation = target == "mpc" or capture_rti is not None

    @property
    def hand_off_set(self) -> tuple[np.ndarray, float]:
        """(P (4, 4), rho): the set {x^T P x <= rho} inside which the target takes over."""
        return self._P.copy(), self._rho

    def level(self, x: np.ndarray) -> float:
        """x^T P x at a public state x (4,), angles wrapped."""
        x = np.array(x, dtype=float)
        for i in (0, 2):
            x[i] -= 2.0 * math.pi * round(x[i] / (2.0 * math.pi))
        return float(x @ self._P @ x)

    def next_mode(self, mode: float, x: np.ndarray) -> float:
        """The mode at a sample, from the previous mode and the state (the module's rule)."""
        level = self.level(x)
        if mode == SWING_UP and level <= self._rho:
            return BALANCE
        if mode == BALANCE and level > self._exit * self._rho:
            return SWING_UP
        return mode

    def _compute(self, context, x, discrete_state) -> Step:
        mode = self.next_mode(context.get_discrete_state(self._mode_index).GetAtIndex(0), x)
        discrete_state.get_mutable_vector(self._mode_index).SetAtIndex(0, mode)
        xw = np.array(x, dtype=float)
        for i in (0, 2):
            xw[i] -= 2.0 * math.pi * round(xw[i] / (2.0 * math.pi))
        memory = context.get_discrete_state(self._adapter_index).get_value()
        if mode == SWING_UP:
            if self._problem is not None:
                discrete_state.get_mutable_vector(self._working_index).SetFromVector(np.zeros(self._problem.horizon))
            if self._rti is not None and self._policy.in_capture(xw):
                discrete_state.get_mutable_vector(self._adapter_index).SetFromVector(
                    self._policy.adapter.step(memory, xw)
                )
                return self._capture(context, xw, discrete_state)
            self._stop_capture(discrete_state)
            u, memory, _ = self._policy.step(xw, memory)
            discrete_state.get_mutable_vector(self._adapter_index).SetFromVector(memory)
            return Step(u)
        self._stop_capture(discrete_state)
        discrete_state.get_mutable_vector(self._adapter_index).SetFromVector(self._policy.adapter.step(memory, xw))
        if self._problem is None:
            return Step(self._design.saturated_lqr(x))
        signs = context.get_discrete_state(self._working_index).get_value()
        if self._exact:
            U, working, info = self._problem.solve(x, signs.astype(np.int8))
            # On a fallback the solver returns an empty working set: the next step starts cold.
            discrete_state.get_mutable_vector(self._working_index).SetFromVector(working.astype(float))
            if info.fallback:
                U = None
        else:
            U = self._problem.solve(x, {int(i): float(signs[i]) for i in np.flatnonzero(signs)})
            stored = np.zeros(self._problem.horizon)
            for i, s in self._problem.last_working.items():
                stored[i] = s
            discrete_state.get_mutable_vector(self._working_index).SetFromVector(stored)
        if U is None:
            return Step(self._design.saturated_lqr(x), fallback=True)
        limit = self._design.torque_limit
        return Step(float(np.clip(U[0], -limit, limit)))

    def _stop_capture(self, discrete_state) -> None:
        if self._rti is not None:
            discrete_state.get_mutable_vector(self._capturing_index).SetAtIndex(0, 0.0)

    def _capture(self, context, xw: np.ndarray, discrete_state) -> Step:
        """One RTI step of the NMPC capture at the wrapped state xw: warm from the Context's plan while the
        capture runs, cold (a clipped-LQR rollout) at its first step."""
        memory = None
        if context.get_discrete_state(self._capturing_index).GetAtIndex(0) != 0.0:
            memory = on_branch_of(
                RtiMemory.from_vector(context.get_discrete_state(self._capture_memory_index).get_value(), self._rti.N),
                xw,
            )
        u, memory, info = self._rti.step(xw, memory)
        discrete_state.get_mutable_vector(self._capture_memory_index).SetFromVector(memory.to_vector())
        discrete_state.get_mutable_vector(self._capturing_index).SetAtIndex(0, 1.0)
        if info["fallback"]:
            return Step(self._policy.clipped_lqr(xw), fallback=True)
        return Step(float(u))


def target_kind(target: str):
    """(kind, config) of a target: the ``lqr`` or ``mpc`` kind with its defaults."""
    from acrobot_drake.controllers.lqr import KIND as LQR_KIND
    from acrobot_drake.controllers.mpc import KIND as MPC_KIND

    kinds = {"lqr": LQR_KIND, "mpc": MPC_KIND}
    if target not in kinds:
        raise ValueError(f"target must be one of {', '.join(TARGETS)}, got {target!r}")
    return kinds[target], kinds[target].config()


def hand_off_set(config: SwingUpConfig, *, design: Design, scenario) -> tuple[np.ndarray, float]:
    """(P (4, 4), rho): the set proven invariant for the target at the scenario's torque limit, as the target
    kind states it (``ControllerKind.invariant_set``; for both targets the clipped LQR's SOS certificate)."""
    kind, target_config = target_kind(config.target)
    proven = kind.invariant_set(target_config, design=design, scenario=scenario) if kind.invariant_set else None
    if proven is None:
        raise ValueError(f"no set is proven invariant for the target {config.target!r}")
    P, rho = proven
    return np.asarray(P, dtype=float), float(rho)


def _build(config: SwingUpConfig, *, design: Design, scenario) -> SwingUpController:
    from acrobot_drake.swingup.energy import model_from_urdf

    P, rho = hand_off_set(config, design=design, scenario=scenario)
    model = model_from_urdf()
    capture_rti = make_rti(NmpcConfig(), design=design, dt=scenario.dt) if config.capture == "nmpc" else None
    policy = SwingUpPolicy(
        law=SpongSwingUp(model=model, gains=config.gains(float(scenario.torque_limit))),
        adapter=config.adapter(model),
        K=np.asarray(design.K, dtype=float).reshape(-1),
        P=P,
        rho=rho,
        capture_factor=config.capture_factor,
    )
    return SwingUpController(
        design=design,
        dt=scenario.dt,
        policy=policy,
        P=P,
        rho=rho,
        target=config.target,
        exit_factor=config.exit_factor,
        capture_rti=capture_rti,
    )


def _invariant_set(config: SwingUpConfig, *, design: Design, scenario):
    """The hand-off set is invariant for the combined controller too: a state in it at a sample puts the
    controller in balance mode (entering switches; leaving needs x^T S x > exit_factor * rho >= rho), where
    it runs the target's law, for which the set is invariant."""
    return hand_off_set(config, design=design, scenario=scenario)


def _validate(config: SwingUpConfig, *, scenario, label: str) -> None:
    for name in ("energy_gain", "energy_sine_gain", "kp", "kd", "top_kp", "adapt_gain", "adapt_limit"):
        check_positive(getattr(config, name), f"{label}.{name}", allow_zero=True)
    check_positive(config.energy_sine_limit, f"{label}.energy_sine_limit", allow_inf=True)
    for name in ("top_power", "adapt_energy_gate", "adapt_q2_gate"):
        check_positive(getattr(config, name), f"{label}.{name}")
    check_choice(config.capture, f"{label}.capture", CAPTURES)
    check_positive(config.capture_factor, f"{label}.capture_factor")
    if config.capture_factor < 1.0:
        raise ScenarioError(
            f"{label}.capture_factor must be >= 1 (1: no capture; the hand-off set lies inside), "
            f"got {config.capture_factor!r}"
        )
    if config.target == "nmpc":
        raise ScenarioError(
            f"{label}.target 'nmpc' is refused: no set is proven invariant for the NMPC at a torque limit "
            f"(the swing-up hands off only inside one); choose one of {', '.join(TARGETS)}"
        )
    check_choice(config.target, f"{label}.target", TARGETS)
    check_positive(config.exit_factor, f"{label}.exit_factor", allow_inf=True)
    if config.exit_factor < 1.0:
        raise ScenarioError(
            f"{label}.exit_factor must be >= 1 (the hand-off set lies inside), got {config.exit_factor!r}"
        )


def _describe(config: SwingUpConfig, *, design: Design, scenario) -> str:
    _, rho = hand_off_set(config, design=design, scenario=scenario)
    mpc = MpcConfig()
    target = "clipped LQR" if config.target == "lqr" else f"MPC (horizon {mpc.horizon}, {mpc.formulation})"
    capture = "clipped-LQR" if config.capture == "lqr" else f"RTI-NMPC (horizon {NmpcConfig().horizon})"
    return (
        f"energy shaping + collocated PFL (k_e {config.energy_gain:g}, k_s {config.energy_sine_gain:g}, "
        f"a_max {config.energy_sine_limit:g}, kp {config.kp:g} -> {config.top_kp:g} at the top, kd {config.kd:g}; "
        f"energy target adapted per pass, gain {config.adapt_gain:g}; {capture} capture below "
        f"{config.capture_factor:g} x the level, not proven) until x'Sx <= {rho:.4g} "
        f"(the clipped LQR's SOS certificate, proven invariant for the target), then {target}; back to swing-up "
        f"beyond {config.exit_factor:g} x that level (not certified). Logs mode (0 swing-up, 1 balance)."
    )


def _memory_bytes(config: SwingUpConfig, *, scenario) -> float | None:
    # The MPC target's and the NMPC capture's, as their kinds estimate them for their defaults.
    total = 0.0
    if config.target == "mpc":
        kind, target_config = target_kind("mpc")
        total += kind.memory_bytes(target_config, scenario=scenario)
    if config.capture == "nmpc":
        from acrobot_drake.controllers.nmpc import KIND as NMPC_KIND

        total += NMPC_KIND.memory_bytes(NmpcConfig(), scenario=scenario)
    return total


KIND = ControllerKind(
    name="swingup",
    config=SwingUpConfig,
    build=_build,
    description="swing-up from hanging (energy shaping + collocated PFL), handed off to lqr or mpc only inside "
    "the clipped LQR's SOS-certified set (invariant for both); mode logged",
    validate=_validate,
    describe=_describe,
    color="goldenrod",
    linestyle="-",
    memory_bytes=_memory_bytes,
    invariant_set=_invariant_set,
)
