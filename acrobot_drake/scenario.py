"""The typed scenario: everything one comparison run depends on.

A :class:`Scenario` is loaded from YAML with Drake's ``yaml_load_typed`` (unknown
keys are errors), overridden from the command line, checked by :func:`validate`,
and written back next to the results as the scenario that was actually run.

All quantities are SI; each field states its unit. State vectors are in the
public order ``[q1, q1dot, q2, q2dot]`` (rad, rad/s, rad, rad/s).
"""

import dataclasses
import math
from importlib import resources
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

#: Controllers that :mod:`acrobot_drake.controllers` can build, by name.
CONTROLLER_NAMES: tuple[str, ...] = ("lqr", "mpc", "mpc_paper", "passive")
#: Terminal costs the MathematicalProgram MPC accepts.
TERMINAL_COSTS: tuple[str, ...] = ("dare", "none")
#: Solvers the MathematicalProgram MPC can be pinned to.
MPC_SOLVERS: tuple[str, ...] = ("clarabel", "osqp", "scs")
#: Formulations of the MathematicalProgram MPC (``acrobot_drake.mpc``).
MPC_FORMULATIONS: tuple[str, ...] = ("active_set", "sparse", "naive")


class ScenarioError(ValueError):
    """A scenario value is malformed or out of range; the message names it."""


@dataclasses.dataclass
class MpcConfig:
    """The MathematicalProgram MPC (``mpc``): one QP, three exact formulations.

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
            every step). All three solve the same QP; see ``acrobot_drake.mpc``.
    """

    horizon: int = 200
    terminal_cost: str = "dare"
    solver: str = "clarabel"
    formulation: str = "active_set"


@dataclasses.dataclass
class PaperMpcConfig:
    """The paper's own MPC (``mpc_paper``, PAPER.md section 3.2).

    Condensed prediction ``Y = F x + G U`` with output matrix C = I, cost
    ``Y^T Qbar Y + W U^T U`` with Qbar = blockdiag(Q, ..., Q) (the scenario's Q), no
    terminal cost, minimised by Newton-Raphson from the previous U.

    Attributes:
        horizon: n = np = nc, in control steps.
        W: input weight, in 1/(N*m)^2. The paper says "the same parameters" as
            the LQR, but W = R = 1 makes this MPC unstable on the Spong
            parameters (closed-loop spectral radius > 1); the default 0.01 is
            the value chosen here (README, "Reproducing the paper").
        newton_tolerance: stop when ||grad P||^2 < this (the paper's epsilon,
            unstated there), in (cost per N*m)^2. P is quadratic, so one
            Newton step leaves only rounding in grad P (cond(H) ~ 4e11 here);
            1e-8 stops after that step, a much smaller value runs to the cap.
        newton_max_iterations: the paper's iteration cap j.
    """

    horizon: int = 200
    W: float = 0.01
    newton_tolerance: float = 1e-8
    newton_max_iterations: int = 10


#: Links a disturbance torque can act on (1: link 1, 2: link 2).
LINKS: tuple[int, ...] = (1, 2)


@dataclasses.dataclass
class SensorConfig:
    """The joint-angle encoders (used only when ``estimator.enabled``).

    Only q1 and q2 are measured, once per control period at t_k; velocities are
    not. A reading is ``wrap(delta * round((q + n) / delta))`` with n ~ N(0,
    noise_std^2) drawn from the scenario's seed and delta = 2 pi /
    counts_per_revolution (no quantisation if 0).

    Attributes:
        counts_per_revolution: encoder resolution, counts per 2 pi rad; 0 for
            an unquantised reading.
        noise_std: standard deviation of the additive Gaussian noise, rad.
        delay_steps: 0 (the estimator at t_k gets the angles of t_k) or 1 (it
            gets those of t_{k-1}; before the first sample the reading is 0).
    """

    counts_per_revolution: int = 0
    noise_std: float = 0.0
    delay_steps: int = 0


@dataclasses.dataclass
class EstimatorConfig:
    """The steady-state discrete Kalman filter (LQE) on the angle readings.

    Designed on the upright zero-order-hold model x_{k+1} = Ad x_k + Bd u_k + w_k,
    y_k = C x_k + v_k (C picks q1, q2) with w ~ N(0, diag(process_noise_std^2))
    and v ~ N(0, diag(measurement_noise_std^2)). Disabled, every controller gets
    the true state (the paper's full state feedback).

    Attributes:
        enabled: feed the controllers the estimate instead of the true state.
        process_noise_std: (4,) per-step standard deviations of w, public order,
            in rad and rad/s; the filter's trust in its model.
        measurement_noise_std: (2,) standard deviations of v for q1 and q2,
            rad. An honest value is sqrt(noise_std^2 + delta^2 / 12) (the
            quantisation error is uniform on +-delta/2).
        initial_estimate: (4,) the estimate before the first reading, public
            order, rad and rad/s.
    """

    enabled: bool = False
    process_noise_std: list[float] = dataclasses.field(default_factory=lambda: [1e-6, 3e-4, 1e-6, 3e-4])
    measurement_noise_std: list[float] = dataclasses.field(default_factory=lambda: [1e-3, 1e-3])
    initial_estimate: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])


@dataclasses.dataclass
class TorquePulse:
    """A torque pulse on one link: ``torque`` N*m on [start, start + duration).

    The torque is a pure moment about the joint axis (+y) applied to the link,
    so a pulse on link 2 also acts on the shoulder coordinate (link 2's
    absolute angle is q1 + q2). start and duration are whole numbers of control
    periods (the disturbance is held like the torque); one period is an impulse
    of torque * dt N*m*s.

    Attributes:
        link: 1 or 2.
        start: s, a multiple of dt.
        duration: s, a positive multiple of dt.
        torque: N*m (any sign).
    """

    link: int = 1
    start: float = 0.0
    duration: float = 0.01
    torque: float = 0.0


@dataclasses.dataclass
class DisturbanceConfig:
    """External torques on the links, besides the motor.

    Attributes:
        pulses: torque pulses (see :class:`TorquePulse`).
        bias_torque: (2,) constant torque on link 1 and link 2 for the whole
            run, N*m (same convention as a pulse).
    """

    pulses: list[TorquePulse] = dataclasses.field(default_factory=list)
    bias_torque: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])


@dataclasses.dataclass
class ModelErrorConfig:
    """The simulated plant differs from the nominal URDF the controllers and
    the filter are designed on. Factors are applied to the parsed plant's
    parameters (MultibodyPlant context), per link [link 1, link 2]; 1 is nominal.

    Attributes:
        mass_scale: scales the link mass and its central inertia together (the
            same shape, denser material).
        com_scale: scales the joint-to-centre-of-mass distance Lc.
        inertia_scale: scales the central rotational inertia only.
    """

    mass_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    com_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])
    inertia_scale: list[float] = dataclasses.field(default_factory=lambda: [1.0, 1.0])

    @property
    def is_nominal(self) -> bool:
        return all(v == 1.0 for v in (*self.mass_scale, *self.com_scale, *self.inertia_scale))


def _default_Q() -> list[list[float]]:
    # Drake's acrobot LQR example weights diag(10, 10, 1, 1) in Drake's order
    # [q1, q2, q1dot, q2dot], here in the public order.
    return np.diag([10.0, 1.0, 10.0, 1.0]).tolist()


@dataclasses.dataclass
class Scenario:
    """One comparison run. Defaults reproduce the paper's experiment (section 4).

    Attributes:
        name: a label written with the results.
        description: one line saying what the scenario shows.
        x0: initial public state [q1, q1dot, q2, q2dot], in rad, rad/s, rad, rad/s.
        dt: control period and zero-order-hold discretisation step, in s.
        duration: simulated time, in s (rounded to a whole number of periods).
        Q: (4, 4) state weight, public order, positive semi-definite; shared by
            the LQR, both MPCs and the common cost metric. Units: 1/rad^2 etc.,
            so that x^T Q x is dimensionless cost.
        R: input weight of the LQR, ``mpc`` and the cost metric, in 1/(N*m)^2;
            positive.
        torque_limit: |u| <= torque_limit, in N*m; ``.inf`` for none. The LQR
            and the paper's MPC clip to it (saturated control), ``mpc`` imposes
            it as a constraint in its QP.
        controllers: which controllers to run, from ``CONTROLLER_NAMES``.
        integrator_accuracy: target accuracy of Drake's error-controlled
            Runge-Kutta 3 integrator for the continuous plant (dimensionless).
        mpc: settings of the MathematicalProgram MPC.
        mpc_paper: settings of the paper's MPC.
        seed: seeds the numpy Generator of every random draw (the encoder
            noise); each controller's run starts from the same seed, so all
            controllers meet the same noise.
        computation_delay: if true, the torque computed at t_k is applied on
            [t_{k+1}, t_{k+2}) (one control period of computation; 0 before).
        sensors: the angle encoders (with ``estimator.enabled``).
        estimator: the Kalman filter; disabled = full state feedback.
        disturbances: external torque pulses and bias.
        model_error: scale factors of the simulated plant against the URDF.
    """

    name: str = "paper"
    description: str = "the paper's experiment: full state feedback, no torque limit, no noise"
    x0: list[float] = dataclasses.field(default_factory=lambda: [0.02, 0.0, 0.001, 0.01])
    dt: float = 0.01
    duration: float = 5.0
    Q: list[list[float]] = dataclasses.field(default_factory=_default_Q)
    R: float = 1.0
    torque_limit: float = math.inf
    controllers: list[str] = dataclasses.field(default_factory=lambda: ["lqr", "mpc", "mpc_paper"])
    integrator_accuracy: float = 1e-8
    mpc: MpcConfig = dataclasses.field(default_factory=MpcConfig)
    mpc_paper: PaperMpcConfig = dataclasses.field(default_factory=PaperMpcConfig)
    seed: int = 0
    computation_delay: bool = False
    sensors: SensorConfig = dataclasses.field(default_factory=SensorConfig)
    estimator: EstimatorConfig = dataclasses.field(default_factory=EstimatorConfig)
    disturbances: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    model_error: ModelErrorConfig = dataclasses.field(default_factory=ModelErrorConfig)

    # Derived values are computed, never stored, so they cannot drift.
    @property
    def x0_array(self) -> np.ndarray:
        """x0 as a float array of shape (4,)."""
        return np.asarray(self.x0, dtype=float)

    @property
    def Q_array(self) -> np.ndarray:
        """Q as a float array of shape (4, 4)."""
        return np.asarray(self.Q, dtype=float)

    @property
    def num_steps(self) -> int:
        """Number of control steps, round(duration / dt)."""
        return int(round(self.duration / self.dt))


def named_scenarios() -> dict[str, Path]:
    """The scenarios shipped with the package, name -> YAML file."""
    folder = resources.files("acrobot_drake") / "scenarios"
    return {Path(str(p)).stem: Path(str(p)) for p in folder.iterdir() if str(p).endswith(".yaml")}


def load_scenario(name_or_path: str | Path | None = None) -> Scenario:
    """Loads a scenario from a shipped name or a YAML file; None gives the defaults.

    Keys absent from the YAML keep their defaults; unknown keys are errors.

    Raises:
        ScenarioError: the file is missing or unreadable, or a key or value is
            not of the schema.
    """
    if name_or_path is None:
        return Scenario()
    shipped = named_scenarios()
    if str(name_or_path) in shipped:
        path = shipped[str(name_or_path)]
    else:
        path = Path(name_or_path)
        if not path.is_file():
            raise ScenarioError(
                f"scenario {str(name_or_path)!r} is neither a shipped scenario "
                f"({', '.join(sorted(shipped))}) nor an existing YAML file"
            )
    try:
        text = path.read_text()
        return yaml_load_typed(schema=Scenario, data=text)
    except Exception as e:  # Drake's loader raises RuntimeError/ValueError/yaml errors.
        message = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise ScenarioError(f"scenario file {str(path)!r}: {message}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text that :func:`load_scenario` reads back equal."""
    return yaml_dump_typed(scenario)


def _check_finite_positive(value: float, what: str, *, allow_inf: bool = False, allow_zero: bool = False) -> None:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise ScenarioError(f"{what} must be a number, got {value!r}")
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise ScenarioError(f"{what} must be finite, got {value!r}")
    if value < 0 or (value == 0 and not allow_zero):
        bound = ">= 0" if allow_zero else "> 0"
        raise ScenarioError(f"{what} must be {bound}, got {value!r}")


def validate(scenario: Scenario) -> Scenario:
    """Checks every value a run depends on; returns the scenario unchanged.

    Raises:
        ScenarioError: naming the first bad value.
    """
    try:
        x0 = np.asarray(scenario.x0, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"x0 must be 4 numbers [q1, q1dot, q2, q2dot], got {scenario.x0!r}") from None
    if x0.shape != (4,):
        raise ScenarioError(f"x0 must have 4 entries [q1, q1dot, q2, q2dot], got {len(x0.ravel())}: {scenario.x0!r}")
    if not np.all(np.isfinite(x0)):
        raise ScenarioError(f"x0 must be finite, got {scenario.x0!r}")
    _check_finite_positive(scenario.dt, "dt (s)")
    _check_finite_positive(scenario.duration, "duration (s)")
    if scenario.duration < scenario.dt:
        raise ScenarioError(f"duration ({scenario.duration!r} s) must be at least one period dt ({scenario.dt!r} s)")
    try:
        Q = np.asarray(scenario.Q, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"Q must be a 4x4 matrix of numbers, got {scenario.Q!r}") from None
    if Q.shape != (4, 4):
        raise ScenarioError(f"Q must be 4x4, got shape {Q.shape}: {scenario.Q!r}")
    if not np.all(np.isfinite(Q)):
        raise ScenarioError(f"Q must be finite, got {scenario.Q!r}")
    if not np.allclose(Q, Q.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(Q).max())):
        raise ScenarioError(f"Q must be symmetric, got {scenario.Q!r}")
    min_eig = float(np.linalg.eigvalsh(Q).min())
    if min_eig < -1e-12 * max(1.0, np.abs(Q).max()):
        raise ScenarioError(
            f"Q must be positive semi-definite, its smallest eigenvalue is {min_eig:.6g}: {scenario.Q!r}"
        )
    if isinstance(scenario.R, bool) or not isinstance(scenario.R, (int, float)) or not math.isfinite(scenario.R):
        raise ScenarioError(f"R must be a finite number, got {scenario.R!r}")
    if scenario.R <= 0:
        raise ScenarioError(f"R must be positive definite (R > 0), got {scenario.R!r}")
    if isinstance(scenario.torque_limit, bool) or not isinstance(scenario.torque_limit, (int, float)):
        raise ScenarioError(f"torque_limit (N*m) must be a number, got {scenario.torque_limit!r}")
    if math.isnan(scenario.torque_limit) or scenario.torque_limit <= 0:
        raise ScenarioError(f"torque_limit (N*m) must be > 0 (.inf for none), got {scenario.torque_limit!r}")
    if not scenario.controllers:
        raise ScenarioError("controllers must name at least one controller")
    for name in scenario.controllers:
        if name not in CONTROLLER_NAMES:
            raise ScenarioError(f"unknown controller {name!r}; choose from {', '.join(CONTROLLER_NAMES)}")
    if len(set(scenario.controllers)) != len(scenario.controllers):
        raise ScenarioError(f"controllers are listed twice: {scenario.controllers!r}")
    _check_finite_positive(scenario.integrator_accuracy, "integrator_accuracy")
    for label, horizon in (("mpc.horizon", scenario.mpc.horizon), ("mpc_paper.horizon", scenario.mpc_paper.horizon)):
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ScenarioError(f"{label} must be an integer >= 1, got {horizon!r}")
    if scenario.mpc.terminal_cost not in TERMINAL_COSTS:
        raise ScenarioError(
            f"mpc.terminal_cost must be one of {', '.join(TERMINAL_COSTS)}, got {scenario.mpc.terminal_cost!r}"
        )
    if scenario.mpc.solver not in MPC_SOLVERS:
        raise ScenarioError(f"mpc.solver must be one of {', '.join(MPC_SOLVERS)}, got {scenario.mpc.solver!r}")
    if scenario.mpc.formulation not in MPC_FORMULATIONS:
        raise ScenarioError(
            f"mpc.formulation must be one of {', '.join(MPC_FORMULATIONS)}, got {scenario.mpc.formulation!r}"
        )
    if scenario.mpc.formulation == "active_set" and scenario.mpc.terminal_cost != "dare":
        raise ScenarioError(
            "mpc.formulation 'active_set' needs mpc.terminal_cost 'dare' (its cost identity uses the DARE "
            f"solution), got {scenario.mpc.terminal_cost!r}; use formulation 'sparse'"
        )
    _check_finite_positive(scenario.mpc_paper.W, "mpc_paper.W")
    _check_finite_positive(scenario.mpc_paper.newton_tolerance, "mpc_paper.newton_tolerance")
    iters = scenario.mpc_paper.newton_max_iterations
    if isinstance(iters, bool) or not isinstance(iters, int) or iters < 1:
        raise ScenarioError(f"mpc_paper.newton_max_iterations must be an integer >= 1, got {iters!r}")
    _validate_extensions(scenario)
    return scenario


def _check_int(value, what: str, *, minimum: int, maximum: int | None = None) -> None:
    if (
        isinstance(value, bool)
        or not isinstance(value, int)
        or value < minimum
        or (maximum is not None and value > maximum)
    ):
        bound = f">= {minimum}" if maximum is None else f"in {minimum}..{maximum}"
        raise ScenarioError(f"{what} must be an integer {bound}, got {value!r}")


def _check_vector(value, what: str, size: int, *, positive: bool = False, nonnegative: bool = False) -> np.ndarray:
    try:
        array = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"{what} must be {size} numbers, got {value!r}") from None
    if array.shape != (size,):
        raise ScenarioError(f"{what} must have {size} entries, got {value!r}")
    if not np.all(np.isfinite(array)):
        raise ScenarioError(f"{what} must be finite, got {value!r}")
    if positive and not np.all(array > 0):
        raise ScenarioError(f"{what} must be > 0, got {value!r}")
    if nonnegative and not np.all(array >= 0):
        raise ScenarioError(f"{what} must be >= 0, got {value!r}")
    return array


def _is_multiple(value: float, dt: float) -> bool:
    return abs(value / dt - round(value / dt)) <= 1e-9 * max(1.0, abs(value / dt))


def _validate_extensions(scenario: Scenario) -> None:
    """The sensor, estimator, actuator, disturbance and model-error fields."""
    if not isinstance(scenario.description, str) or "\n" in scenario.description:
        raise ScenarioError(f"description must be one line of text, got {scenario.description!r}")
    _check_int(scenario.seed, "seed", minimum=0)
    if not isinstance(scenario.computation_delay, bool):
        raise ScenarioError(f"computation_delay must be true or false, got {scenario.computation_delay!r}")
    sensors, estimator = scenario.sensors, scenario.estimator
    _check_int(sensors.counts_per_revolution, "sensors.counts_per_revolution", minimum=0)
    _check_finite_positive(sensors.noise_std, "sensors.noise_std (rad)", allow_zero=True)
    _check_int(sensors.delay_steps, "sensors.delay_steps", minimum=0, maximum=1)
    if not isinstance(estimator.enabled, bool):
        raise ScenarioError(f"estimator.enabled must be true or false, got {estimator.enabled!r}")
    if not estimator.enabled and sensors != SensorConfig():
        # Without the filter the controllers see the true state: sensor
        # settings would silently do nothing.
        raise ScenarioError("sensors are set but estimator.enabled is false; the sensors feed only the estimator")
    _check_vector(estimator.process_noise_std, "estimator.process_noise_std", 4, nonnegative=True)
    _check_vector(estimator.measurement_noise_std, "estimator.measurement_noise_std", 2, positive=True)
    _check_vector(estimator.initial_estimate, "estimator.initial_estimate", 4)
    disturbances = scenario.disturbances
    _check_vector(disturbances.bias_torque, "disturbances.bias_torque (N*m)", 2)
    for i, pulse in enumerate(disturbances.pulses):
        label = f"disturbances.pulses[{i}]"
        if isinstance(pulse.link, bool) or pulse.link not in LINKS:
            raise ScenarioError(f"{label}.link must be 1 or 2, got {pulse.link!r}")
        _check_finite_positive(pulse.start, f"{label}.start (s)", allow_zero=True)
        _check_finite_positive(pulse.duration, f"{label}.duration (s)")
        for what, value in (("start", pulse.start), ("duration", pulse.duration)):
            if not _is_multiple(value, scenario.dt):
                raise ScenarioError(
                    f"{label}.{what} must be a whole number of periods dt = {scenario.dt!r} s, got {value!r}"
                )
        if (
            isinstance(pulse.torque, bool)
            or not isinstance(pulse.torque, (int, float))
            or not math.isfinite(pulse.torque)
        ):
            raise ScenarioError(f"{label}.torque (N*m) must be a finite number, got {pulse.torque!r}")
    error = scenario.model_error
    for what in ("mass_scale", "com_scale", "inertia_scale"):
        _check_vector(getattr(error, what), f"model_error.{what}", 2, positive=True)
