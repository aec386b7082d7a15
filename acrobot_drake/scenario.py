"""The typed scenario: everything one comparison run depends on.

A :class:`Scenario` is loaded from YAML with Drake's ``yaml_load_typed`` (unknown
keys are errors), overridden from the command line (a few common flags, and
``--scenario-text`` YAML merged onto it: :func:`merge_yaml`), checked by
:func:`validate`, and written back next to the results as the scenario that was
actually run (every controller instance's config resolved).

The scenario holds the values every controller and the metrics share (x0, dt,
Q, R, the torque limit), the controller instances to run with their typed
configs (:mod:`acrobot_drake.controllers`), and each loop feature's config
(defined in its module under :mod:`acrobot_drake.loop`).

All quantities are SI; each field states its unit. State vectors are in the
public order ``[q1, q1dot, q2, q2dot]`` (rad, rad/s, rad, rad/s).
"""

import dataclasses
import math
import typing
from importlib import resources
from pathlib import Path

import numpy as np
import yaml
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from acrobot_drake import controllers as controller_registry
from acrobot_drake.checks import ScenarioError, check_choice, check_positive
from acrobot_drake.controllers import ControllerConfig
from acrobot_drake.loop.disturbances import DisturbanceConfig, TorquePulse
from acrobot_drake.loop.estimator import EstimatorConfig
from acrobot_drake.loop.model_error import ModelErrorConfig
from acrobot_drake.loop.sensors import SensorConfig
from acrobot_drake.loop.watchdog import EarlyStopConfig

__all__ = [
    "DisturbanceConfig",
    "EarlyStopConfig",
    "EstimatorConfig",
    "ModelErrorConfig",
    "Scenario",
    "ScenarioError",
    "SensorConfig",
    "TorquePulse",
    "dump_scenario",
    "load_scenario",
    "merge_yaml",
    "named_scenarios",
    "validate",
]


#: The error-controlled explicit integrators a scenario may choose (Drake's names).
INTEGRATORS: tuple[str, ...] = ("runge_kutta5", "runge_kutta3", "bogacki_shampine3", "runge_kutta2")
#: Bounds of integrator_accuracy (dimensionless).
MIN_INTEGRATOR_ACCURACY, MAX_INTEGRATOR_ACCURACY = 1e-12, 1e-1
#: |q1|, |q2| of x0 at most this, rad (angles are wrapped; a larger start is a typo).
MAX_INITIAL_ANGLE = 100.0
#: Largest magnitude of Q's entries and of R (and 1 / this the smallest R).
MAX_WEIGHT = 1e12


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
            every controller that uses them and the common cost metric. Units: 1/rad^2 etc.,
            so that x^T Q x is dimensionless cost.
        R: input weight of the LQR, the MPCs and the cost metric, in 1/(N*m)^2;
            positive.
        torque_limit: |u| <= torque_limit, in N*m; ``.inf`` for none. The LQR
            and the paper's MPC clip to it (saturated control), ``mpc`` imposes
            it as a constraint in its QP.
        controllers: the controller instances to run, by name, in order: each
            a name configured in ``controller_configs`` or a controller kind's
            name (its defaults); see :mod:`acrobot_drake.controllers`.
        controller_configs: instance name -> its typed config, the kind given
            by the YAML tag (``mpc_n50: !MpcConfig {horizon: 50}``); a name
            absent here runs its kind's defaults. :func:`validate` fills in
            every instance that runs, so the scenario written with the results
            states every setting.
        integrator: the error-controlled integrator of the continuous plant,
            one of ``INTEGRATORS`` (Drake's names): ``runge_kutta5`` by default
            (Dormand-Prince 5(4); at 1e-11 it conserves the passive acrobot's
            energy as well as Drake's default ``runge_kutta3`` at 1e-8 does
            and is 1.6-2.3x faster here: docs/architecture.md); its largest
            step is dt. ``runge_kutta3`` is the Simulator's own default.
        integrator_accuracy: its target accuracy (dimensionless).
        seed: seeds the numpy Generator of every random draw (the encoder
            noise); each controller's run starts from the same seed, so all
            controllers meet the same noise.
        computation_delay: if true, the torque computed at t_k is applied on
            [t_{k+1}, t_{k+2}) (one control period of computation; 0 before).
        sensors: the angle encoders (with ``estimator.enabled``).
        estimator: the Kalman filter; disabled = full state feedback.
        disturbances: external torque pulses and bias.
        model_error: scale factors of the simulated plant against the URDF.
        early_stop: end a run once its outcome is known (lost, or inside a
            proven invariant set); off by default, on in sweeps.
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
    controller_configs: dict[str, ControllerConfig] = dataclasses.field(default_factory=dict)
    integrator: str = "runge_kutta5"
    integrator_accuracy: float = 1e-11
    seed: int = 0
    computation_delay: bool = False
    sensors: SensorConfig = dataclasses.field(default_factory=SensorConfig)
    estimator: EstimatorConfig = dataclasses.field(default_factory=EstimatorConfig)
    disturbances: DisturbanceConfig = dataclasses.field(default_factory=DisturbanceConfig)
    model_error: ModelErrorConfig = dataclasses.field(default_factory=ModelErrorConfig)
    early_stop: EarlyStopConfig = dataclasses.field(default_factory=EarlyStopConfig)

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
    except OSError as e:
        raise ScenarioError(f"scenario file {str(path)!r}: {e.strerror or e}") from None
    return _load(text, defaults=Scenario(), where=f"scenario file {str(path)!r}")


def merge_yaml(scenario: Scenario, text: str) -> Scenario:
    """``scenario`` with the YAML mapping ``text`` merged onto it (``--scenario-text``).

    Keys given replace the scenario's values (nested configs are merged key by
    key; ``controller_configs`` entries are added or replaced); others keep them.
    """
    return _load(text, defaults=scenario, where="--scenario-text")


class _StrictLoader(yaml.SafeLoader):
    """Plain YAML with two changes: a key given twice in one mapping is an
    error, and Drake's type tags (``!MpcConfig``) read as plain mappings."""

    def construct_mapping(self, node, deep=False):
        seen = set()
        for key_node, _ in node.value:
            key = self.construct_object(key_node, deep=deep)
            if key in seen:
                raise ScenarioError(f"key {key!r} is given twice (line {key_node.start_mark.line + 1})")
            seen.add(key)
        return super().construct_mapping(node, deep=deep)


_StrictLoader.add_multi_constructor("!", lambda loader, suffix, node: loader.construct_mapping(node))


def _shape_errors(data: dict, schema) -> None:
    """Names a top-level value of the wrong shape (a list where a number goes,
    a number where a list or a mapping goes), before Drake's loader gives a
    message that does not name it."""
    for field in dataclasses.fields(schema):
        if field.name not in data:
            continue
        value, kind = data[field.name], typing.get_origin(field.type) or field.type
        if kind is list and not isinstance(value, list):
            raise ScenarioError(f"{field.name} must be a list, got {value!r}")
        if kind is dict and not isinstance(value, dict):
            raise ScenarioError(f"{field.name} must be a mapping (name: config), got {value!r}")
        if dataclasses.is_dataclass(kind) and not isinstance(value, dict):
            raise ScenarioError(f"{field.name} must be a mapping of its fields, got {value!r}")
        if kind in (float, int) and isinstance(value, (list, dict)):
            raise ScenarioError(f"{field.name} must be a number, got {value!r}")
        if kind is str and isinstance(value, (list, dict)):
            raise ScenarioError(f"{field.name} must be text, got {value!r}")


def _load(text: str, *, defaults: Scenario, where: str) -> Scenario:
    try:
        data = yaml.load(text, Loader=_StrictLoader)
    except ScenarioError as e:
        raise ScenarioError(f"{where}: {e}") from None
    except yaml.YAMLError as e:
        raise ScenarioError(f"{where}: not valid YAML: {str(e).splitlines()[0]}") from None
    if data is None:
        raise ScenarioError(f"{where} is empty; give at least one key (e.g. name: mine), or {{}} for the defaults")
    if not isinstance(data, dict):
        raise ScenarioError(f"{where} must be a mapping of scenario keys, got {data!r}")
    try:
        _shape_errors(data, Scenario)
    except ScenarioError as e:
        raise ScenarioError(f"{where}: {e}") from None
    try:
        return yaml_load_typed(schema=Scenario, data=text, defaults=defaults)
    except Exception as e:  # Drake's loader raises RuntimeError/ValueError/yaml errors.
        message = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        if "controller_configs" in text and ("unknown to the schema" in message or "type tag" in message):
            message += " (give each controller_configs entry its kind as a YAML tag, e.g. !MpcConfig {horizon: 50})"
        raise ScenarioError(f"{where}: {message}") from None


def dump_scenario(scenario: Scenario) -> str:
    """The scenario as YAML text that :func:`load_scenario` reads back equal."""
    return yaml_dump_typed(scenario)


def validate(scenario: Scenario) -> Scenario:
    """Checks every value a run depends on.

    Returns:
        The scenario with every running controller instance's config resolved
        into ``controller_configs`` (a kind's defaults where none was given).

    Raises:
        ScenarioError: naming the first bad value.
    """
    from acrobot_drake.loop import FEATURES

    try:
        x0 = np.asarray(scenario.x0, dtype=float)
    except (TypeError, ValueError):
        raise ScenarioError(f"x0 must be 4 numbers [q1, q1dot, q2, q2dot], got {scenario.x0!r}") from None
    if x0.shape != (4,):
        raise ScenarioError(f"x0 must have 4 entries [q1, q1dot, q2, q2dot], got {len(x0.ravel())}: {scenario.x0!r}")
    if not np.all(np.isfinite(x0)):
        raise ScenarioError(f"x0 must be finite, got {scenario.x0!r}")
    from acrobot_drake.loop import RUNAWAY_SPEED
    from acrobot_drake.state import ANGLE_INDICES, PUBLIC_STATE_NAMES

    for i, (name, value) in enumerate(zip(PUBLIC_STATE_NAMES, x0, strict=True)):
        bound, unit = (MAX_INITIAL_ANGLE, "rad") if i in ANGLE_INDICES else (RUNAWAY_SPEED, "rad/s")
        if abs(value) > bound:
            why = "a run stops once a joint is faster" if unit == "rad/s" else "a start is a few turns at most"
            raise ScenarioError(f"x0's {name} = {value!r} {unit} is beyond +-{bound:g} {unit} ({why})")
    if not isinstance(scenario.name, str) or not scenario.name:
        raise ScenarioError(f"name must be a non-empty string, got {scenario.name!r}")
    if not isinstance(scenario.description, str) or "\n" in scenario.description:
        raise ScenarioError(f"description must be one line of text, got {scenario.description!r}")
    check_positive(scenario.dt, "dt (s)")
    check_positive(scenario.duration, "duration (s)")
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
    # Drake's Riccati solvers lose the stabilising solution to rounding long
    # before weights reach these magnitudes; 1e12 is far beyond any useful one.
    if np.abs(Q).max() > MAX_WEIGHT or not 1.0 / MAX_WEIGHT <= scenario.R <= MAX_WEIGHT:
        raise ScenarioError(
            f"Q's entries and R must be within [{1 / MAX_WEIGHT:g}, {MAX_WEIGHT:g}] in magnitude (R > 0), got "
            f"max |Q| = {np.abs(Q).max():g}, R = {scenario.R!r}"
        )
    if isinstance(scenario.torque_limit, bool) or not isinstance(scenario.torque_limit, (int, float)):
        raise ScenarioError(f"torque_limit (N*m) must be a number, got {scenario.torque_limit!r}")
    if math.isnan(scenario.torque_limit) or scenario.torque_limit <= 0:
        raise ScenarioError(f"torque_limit (N*m) must be > 0 (.inf for none), got {scenario.torque_limit!r}")
    check_choice(scenario.integrator, "integrator", INTEGRATORS)
    check_positive(scenario.integrator_accuracy, "integrator_accuracy")
    if not MIN_INTEGRATOR_ACCURACY <= scenario.integrator_accuracy <= MAX_INTEGRATOR_ACCURACY:
        raise ScenarioError(
            f"integrator_accuracy must be in [{MIN_INTEGRATOR_ACCURACY:g}, {MAX_INTEGRATOR_ACCURACY:g}] (finer than "
            "1e-12 the error-controlled integrator cannot get, in double precision), "
            f"got {scenario.integrator_accuracy!r}"
        )
    from acrobot_drake.checks import check_int

    check_int(scenario.seed, "seed", minimum=0)
    if not isinstance(scenario.controllers, list) or not all(isinstance(n, str) for n in scenario.controllers):
        raise ScenarioError(f"controllers must be a list of names, e.g. [lqr, mpc], got {scenario.controllers!r}")
    if not scenario.controllers:
        raise ScenarioError("controllers must name at least one controller")
    if len(set(scenario.controllers)) != len(scenario.controllers):
        raise ScenarioError(f"controllers are listed twice: {scenario.controllers!r}")
    resolved = dict(scenario.controller_configs)
    for name in scenario.controllers:
        kind, config = controller_registry.resolve(name, scenario.controller_configs)
        kind.validate(config, scenario=scenario, label=f"controller_configs.{name}")
        resolved[name] = config
    for name, config in scenario.controller_configs.items():
        if name not in scenario.controllers:
            kind = controller_registry.kind_of(config)
            kind.validate(config, scenario=scenario, label=f"controller_configs.{name}")
    for feature in FEATURES:
        feature.validate(scenario)
    return dataclasses.replace(scenario, controller_configs=resolved)


def with_horizon(scenario: Scenario, horizon: int) -> Scenario:
    """Every running controller instance that has a ``horizon`` gets this one
    (``--horizon``); the others are unchanged."""
    configs = dict(scenario.controller_configs)
    for name in scenario.controllers:
        _, config = controller_registry.resolve(name, configs)
        if any(f.name == "horizon" for f in dataclasses.fields(config)):
            configs[name] = dataclasses.replace(config, horizon=horizon)
    return dataclasses.replace(scenario, controller_configs=configs)
