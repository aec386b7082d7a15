"""The sweep specification: a base scenario plus axes, typed and loaded from YAML.

A :class:`SweepSpec` is read with Drake's ``yaml_load_typed`` (unknown keys are
errors), checked by :func:`validate_spec`, expanded by :func:`work_items` into a
deterministic list of work items (plain dicts), and written back next to the
results as ``sweep.yaml``.

Axes (each optional; every one is crossed with every torque limit and controller):

- ``grids``: 2-D grids on any pair of public state coordinates (q1, q1dot, q2,
  q2dot), the other two held at ``at``;
- ``rays``: rays from upright in given 4-D directions (or a fan of directions in
  the plane of two coordinates); the radius per ray by bisection (success was
  monotone in the radius along every ray tried here) or on a radius grid;
- ``samples``: uniform random 4-D initial states from a seeded numpy Generator,
  the same states for every controller and limit (paired comparison);
- ``robustness``: a scenario field (seed, sensor noise, model error, computation
  delay) taken through given values, each value run from given initial states.

State vectors are public order ``[q1, q1dot, q2, q2dot]`` in rad and rad/s.
"""

import copy
import dataclasses
import math
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_dump_typed, yaml_load_typed

from acrobot_drake.controllers import resolve
from acrobot_drake.scenario import Scenario, ScenarioError, load_scenario, validate
from acrobot_drake.state import PUBLIC_STATE_NAMES

#: Coordinates a grid or a fan can be laid on, public order.
STATE_AXES: tuple[str, ...] = PUBLIC_STATE_NAMES
RAY_METHODS: tuple[str, ...] = ("bisection", "grid")


class SpecError(ValueError):
    """A sweep spec value is malformed or out of range; the message names it."""


@dataclasses.dataclass
class GridSlice:
    """A 2-D grid of initial states on two state coordinates.

    Attributes:
        name: a label for tables and figure names (default ``<a>-<b>``).
        axes: the two coordinates, from :data:`STATE_AXES`, e.g. [q1, q2].
        min, max: the grid's first and last value per axis (rad or rad/s).
        num: points per axis (>= 2), cell centres at numpy ``linspace(min, max, num)``.
        at: (4,) the state the other two coordinates are held at.
        shear: lays the grid along a band: the point (x, y) of the grid is the
            state with coordinate a = x and coordinate b = y + shear * x
            (dimensionless, or s for a velocity against an angle). 0 gives the
            plain grid on (a, b); -2.3 on (q1, q2) follows the thin band
            q2 ~ -2.3 q1 where clipped LQR balances, so few cells are wasted
            far from it. Cell areas are unchanged by a shear.
    """

    name: str = ""
    axes: list[str] = dataclasses.field(default_factory=lambda: ["q1", "q2"])
    # The default: the (q1, q2) slice at zero speed, sheared along the band
    # q2 ~ -2.3 q1 where clipped LQR balances at 3 N*m (it reaches |q1| ~ 0.2 rad
    # and is ~0.1 rad wide in q2 + 2.3 q1; the NMPC's band is wider and longer),
    # in cells of 0.025 x 0.02 rad.
    min: list[float] = dataclasses.field(default_factory=lambda: [-0.25, -0.08])
    max: list[float] = dataclasses.field(default_factory=lambda: [0.25, 0.08])
    num: list[int] = dataclasses.field(default_factory=lambda: [21, 9])
    at: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    shear: float = -2.3

    @property
    def label(self) -> str:
        return self.name or "-".join(self.axes)

    def values(self) -> tuple[np.ndarray, np.ndarray]:
        """The grid's values along its first and second axis."""
        return tuple(np.linspace(self.min[k], self.max[k], self.num[k]) for k in range(2))

    def point(self, x: float, y: float) -> list[float]:
        """The initial state (4,) at grid point (x, y)."""
        a, b = (STATE_AXES.index(name) for name in self.axes)
        x0 = [float(v) for v in self.at]
        x0[a], x0[b] = float(x), float(y) + float(self.shear) * float(x)
        return x0

    @property
    def cell_area(self) -> float:
        """Area of one grid cell in the (a, b) plane (rad^2 etc.), shear-invariant."""
        return float(np.prod([(self.max[k] - self.min[k]) / (self.num[k] - 1) for k in range(2)]))


@dataclasses.dataclass
class RaySet:
    """Rays from upright: x0 = radius * d / |d| for each direction d.

    Attributes:
        name: a label (default ``rays<index>``).
        directions: (M, 4) directions in public order; |d| is the Euclidean
            norm of the mixed rad / rad/s vector.
        fan_axes: two coordinates; with ``fan_num`` > 0 adds ``fan_num``
            directions evenly spaced in angle over the full circle in their plane.
        fan_num: number of fan directions (0: none).
        method: ``bisection`` (``bisection_steps`` runs per ray in
            [0, max_radius], assuming success is monotone in the radius) or
            ``grid`` (one run per radius in ``radii``).
        max_radius: the bisection's upper end.
        bisection_steps: runs per ray for ``bisection``; the radius is known to
            max_radius / 2**steps.
        radii: the radius grid for ``grid``, increasing, > 0.
    """

    name: str = ""
    directions: list[list[float]] = dataclasses.field(default_factory=list)
    fan_axes: list[str] = dataclasses.field(default_factory=lambda: ["q1", "q2"])
    fan_num: int = 0
    method: str = "bisection"
    max_radius: float = 1.0
    bisection_steps: int = 8
    radii: list[float] = dataclasses.field(default_factory=list)

    def unit_directions(self) -> np.ndarray:
        """(M, 4) unit directions: the listed ones, then the fan."""
        rows = [np.asarray(d, dtype=float) for d in self.directions]
        if self.fan_num > 0:
            a, b = (STATE_AXES.index(name) for name in self.fan_axes)
            for angle in 2.0 * np.pi * np.arange(self.fan_num) / self.fan_num:
                d = np.zeros(4)
                d[a], d[b] = math.cos(angle), math.sin(angle)
                rows.append(d)
        if not rows:
            return np.zeros((0, 4))
        dirs = np.vstack(rows)
        return dirs / np.linalg.norm(dirs, axis=1, keepdims=True)


@dataclasses.dataclass
class SampleSet:
    """Uniform random initial states in a 4-D box.

    Attributes:
        name: a label (default ``samples<index>``).
        num: number of states.
        low, high: (4,) the box, public order, rad and rad/s.
        seed: seeds ``numpy.random.default_rng``; the states are drawn once, in
            the driver, and shared by every controller and limit.
    """

    name: str = ""
    num: int = 0
    low: list[float] = dataclasses.field(default_factory=lambda: [-0.2, -0.5, -0.5, -0.5])
    high: list[float] = dataclasses.field(default_factory=lambda: [0.2, 0.5, 0.5, 0.5])
    seed: int = 0

    def states(self) -> np.ndarray:
        """(num, 4) the drawn states."""
        rng = np.random.default_rng(self.seed)
        return rng.uniform(np.asarray(self.low, dtype=float), np.asarray(self.high, dtype=float), size=(self.num, 4))

    @property
    def volume(self) -> float:
        """The box's volume, rad^2 (rad/s)^2."""
        return float(np.prod(np.asarray(self.high, dtype=float) - np.asarray(self.low, dtype=float)))


#: Scenario fields a robustness axis can take through values -> what the value means.
ROBUSTNESS_FIELDS: dict[str, str] = {
    "seed": "the scenario's seed (integer values): the encoder-noise realisation",
    "sensors.noise_std": "encoder noise standard deviation, rad (the base scenario must enable the estimator)",
    "sensors.counts_per_revolution": "encoder resolution, counts per turn (integer values; 0 = unquantised)",
    "computation_delay": "0 or 1: the torque applied one period late",
    "model_error.mass_scale": "both links' mass scale factor (dimensionless)",
    "model_error.com_scale": "both links' centre-of-mass distance scale factor",
    "model_error.inertia_scale": "both links' inertia scale factor",
    "model_error.mass_scale[2]": "link 2's mass scale factor only",
    "model_error.com_scale[2]": "link 2's centre-of-mass distance scale factor only",
    "model_error.inertia_scale[2]": "link 2's inertia scale factor only",
}


@dataclasses.dataclass
class RobustnessAxis:
    """A scenario field taken through values; each value is run from every x0.

    Attributes:
        name: a label (default the field).
        field: one of :data:`ROBUSTNESS_FIELDS`.
        values: the field's values (integers for seed and counts, 0/1 for the delay).
        x0: (M, 4) initial states listed explicitly.
        samples: random initial states added to ``x0`` (``num`` 0: none).
    """

    name: str = ""
    field: str = "seed"
    values: list[float] = dataclasses.field(default_factory=list)
    x0: list[list[float]] = dataclasses.field(default_factory=list)
    samples: SampleSet = dataclasses.field(default_factory=SampleSet)

    def states(self) -> np.ndarray:
        rows = [np.asarray(x, dtype=float) for x in self.x0]
        if self.samples.num > 0:
            rows.extend(self.samples.states())
        return np.vstack(rows) if rows else np.zeros((0, 4))


@dataclasses.dataclass
class SweepSpec:
    """One sweep: a base scenario, the controllers and limits, and the axes.

    Attributes:
        name: a label written with the results.
        description: one line saying what the sweep shows.
        base: a shipped scenario name or a scenario YAML file (its x0,
            controllers and torque_limit are replaced per run).
        duration: simulated time of every run, s (replaces the base's).
        controllers: controller instances: a kind's name (its defaults) or a
            name the base scenario configures in its ``controller_configs``.
        torque_limits: motor limits, N*m (``.inf`` for none).
        grids, rays, samples, robustness: the axes (see the module docstring).
        estimate_from_x0: when the base runs the Kalman filter, start its
            estimate at each run's angles with zero speeds ([q1, 0, q2, 0]: the
            encoders are read once before the start, velocities are unknown, as
            the shipped encoder scenarios do for their x0); false keeps the base's
            ``estimator.initial_estimate`` for every x0.
        lost_angle: rad; a run ends as lost once |q1| or |q2| passes it
            (``.inf``: never), and as balanced once its state is inside the
            set proven invariant for its controller and limit, where the
            controller's kind has one (``early_stop`` of the scenario; a test
            shows it changes no label).
        stop_inside_proven_sets: use those sets (for runs whose loop is the
            one they are proven for: the true state fed back, no delay, no
            disturbance, the nominal plant); false runs until lost or the end.
    """

    name: str = "roa-3nm"
    description: str = "ROA of every balancing controller at 3 N*m on the (q1, q2) slice at zero speed"
    base: str = "torque-limited"
    duration: float = 5.0
    controllers: list[str] = dataclasses.field(default_factory=lambda: ["lqr", "mpc", "mpc_paper", "nmpc"])
    torque_limits: list[float] = dataclasses.field(default_factory=lambda: [3.0])
    grids: list[GridSlice] = dataclasses.field(default_factory=lambda: [GridSlice()])
    rays: list[RaySet] = dataclasses.field(default_factory=list)
    samples: list[SampleSet] = dataclasses.field(default_factory=list)
    robustness: list[RobustnessAxis] = dataclasses.field(default_factory=list)
    estimate_from_x0: bool = True
    lost_angle: float = 1.0
    stop_inside_proven_sets: bool = True


def load_spec(path: str | Path | None) -> SweepSpec:
    """Loads a spec file; None gives the default spec.

    Raises:
        SpecError: missing file, unknown key or a value not of the schema.
    """
    if path is None:
        return SweepSpec()
    path = Path(path)
    if not path.is_file():
        raise SpecError(f"sweep spec {str(path)!r} is not an existing YAML file")
    try:
        return yaml_load_typed(schema=SweepSpec, data=path.read_text())
    except Exception as e:  # Drake's loader raises RuntimeError/ValueError/yaml errors.
        message = str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__
        raise SpecError(f"sweep spec {str(path)!r}: {message}") from None


def dump_spec(spec: SweepSpec) -> str:
    """The spec as YAML that :func:`load_spec` reads back equal."""
    return yaml_dump_typed(spec)


def _number(value, what: str, *, positive=False, nonnegative=False, allow_inf=False) -> float:
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise SpecError(f"{what} must be a number, got {value!r}")
    if math.isnan(value) or (math.isinf(value) and not allow_inf):
        raise SpecError(f"{what} must be finite, got {value!r}")
    if positive and not value > 0:
        raise SpecError(f"{what} must be > 0, got {value!r}")
    if nonnegative and value < 0:
        raise SpecError(f"{what} must be >= 0, got {value!r}")
    return float(value)


def _integer(value, what: str, *, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int) or value < minimum:
        raise SpecError(f"{what} must be an integer >= {minimum}, got {value!r}")
    return value


def _state(value, what: str) -> None:
    if not isinstance(value, list) or len(value) != 4:
        raise SpecError(f"{what} must be 4 numbers [q1, q1dot, q2, q2dot], got {value!r}")
    for k, v in enumerate(value):
        _number(v, f"{what}[{k}]")


def _axes_pair(value, what: str) -> None:
    if not isinstance(value, list) or len(value) != 2 or any(a not in STATE_AXES for a in value):
        raise SpecError(f"{what} must be two of {', '.join(STATE_AXES)}, got {value!r}")
    if value[0] == value[1]:
        raise SpecError(f"{what} names {value[0]!r} twice")


def _sample_set(s: SampleSet, what: str) -> None:
    _integer(s.num, f"{what}.num", minimum=0)
    _state(s.low, f"{what}.low")
    _state(s.high, f"{what}.high")
    if any(h < lo for lo, h in zip(s.low, s.high, strict=True)):
        raise SpecError(f"{what}.high must be >= low in every coordinate, got low {s.low!r}, high {s.high!r}")
    _integer(s.seed, f"{what}.seed", minimum=0)


def apply_field(scenario: Scenario, field: str, value: float) -> Scenario:
    """A copy of ``scenario`` with a robustness field set to ``value``.

    Raises:
        SpecError: an unknown field, or a value the field cannot take.
    """
    if field not in ROBUSTNESS_FIELDS:
        raise SpecError(f"robustness field {field!r} is not one of {', '.join(ROBUSTNESS_FIELDS)}")
    sc = copy.deepcopy(scenario)
    if field in ("seed", "sensors.counts_per_revolution", "computation_delay"):
        if float(value) != round(float(value)):
            raise SpecError(f"robustness values of {field!r} must be whole numbers, got {value!r}")
        whole = int(round(float(value)))
        if field == "seed":
            sc.seed = whole
        elif field == "sensors.counts_per_revolution":
            sc.sensors.counts_per_revolution = whole
        else:
            if whole not in (0, 1):
                raise SpecError(f"robustness values of 'computation_delay' must be 0 or 1, got {value!r}")
            sc.computation_delay = bool(whole)
    elif field == "sensors.noise_std":
        sc.sensors.noise_std = float(value)
    else:
        name = field.removeprefix("model_error.")
        links = [1] if name.endswith("[2]") else [0, 1]
        name = name.removesuffix("[2]")
        scales = list(getattr(sc.model_error, name))
        for i in links:
            scales[i] = float(value)
        setattr(sc.model_error, name, scales)
    return sc


def run_scenario(
    base: Scenario,
    *,
    duration: float,
    controller: str,
    torque_limit: float,
    x0,
    estimate_from_x0: bool = True,
    lost_angle: float | None = None,
) -> Scenario:
    """The scenario of one run: the base with one controller, limit, duration and x0
    (and, with ``estimate_from_x0`` and the filter enabled, its initial estimate [q1, 0, q2, 0])."""
    sc = copy.deepcopy(base)
    sc.duration = float(duration)
    sc.controllers = [controller]
    sc.torque_limit = float(torque_limit)
    sc.x0 = [float(v) for v in x0]
    if lost_angle is not None:
        sc.early_stop = dataclasses.replace(sc.early_stop, enabled=True, lost_angle=float(lost_angle))
    if estimate_from_x0 and sc.estimator.enabled:
        sc.estimator.initial_estimate = [sc.x0[0], 0.0, sc.x0[2], 0.0]
    return sc


def validate_spec(spec: SweepSpec) -> Scenario:
    """Checks every value of the spec, and every distinct non-x0 scenario it runs.

    Returns:
        The base scenario, loaded.

    Raises:
        SpecError: naming the first bad value.
    """
    if not isinstance(spec.description, str) or "\n" in spec.description:
        raise SpecError(f"description must be one line of text, got {spec.description!r}")
    try:
        base = load_scenario(spec.base)
    except ScenarioError as e:
        raise SpecError(f"base: {e}") from None
    _number(spec.duration, "duration (s)", positive=True)
    if isinstance(spec.lost_angle, bool) or not isinstance(spec.lost_angle, (int, float)) or not spec.lost_angle > 0:
        raise SpecError(f"lost_angle (rad) must be > 0 (.inf for never), got {spec.lost_angle!r}")
    if not isinstance(spec.stop_inside_proven_sets, bool):
        raise SpecError(f"stop_inside_proven_sets must be true or false, got {spec.stop_inside_proven_sets!r}")
    if not isinstance(spec.estimate_from_x0, bool):
        raise SpecError(f"estimate_from_x0 must be true or false, got {spec.estimate_from_x0!r}")
    if not spec.controllers:
        raise SpecError("controllers must name at least one controller")
    for name in spec.controllers:
        try:
            resolve(name, base.controller_configs)
        except ScenarioError as e:
            raise SpecError(f"controllers: {e}") from None
    if len(set(spec.controllers)) != len(spec.controllers):
        raise SpecError(f"controllers are listed twice: {spec.controllers!r}")
    if not spec.torque_limits:
        raise SpecError("torque_limits must list at least one limit (N*m; .inf for none)")
    for k, limit in enumerate(spec.torque_limits):
        _number(limit, f"torque_limits[{k}] (N*m)", positive=True, allow_inf=True)
    if len(set(spec.torque_limits)) != len(spec.torque_limits):
        raise SpecError(f"torque_limits are listed twice: {spec.torque_limits!r}")
    for g, grid in enumerate(spec.grids):
        what = f"grids[{g}]"
        _axes_pair(grid.axes, f"{what}.axes")
        for key in ("min", "max", "num"):
            value = getattr(grid, key)
            if not isinstance(value, list) or len(value) != 2:
                raise SpecError(f"{what}.{key} must have 2 entries (one per axis), got {value!r}")
        for k in range(2):
            lo = _number(grid.min[k], f"{what}.min[{k}]")
            hi = _number(grid.max[k], f"{what}.max[{k}]")
            if not hi > lo:
                raise SpecError(f"{what}.max[{k}] must be > min[{k}], got min {lo!r}, max {hi!r}")
            _integer(grid.num[k], f"{what}.num[{k}]", minimum=2)
        _state(grid.at, f"{what}.at")
        _number(grid.shear, f"{what}.shear")
    labels = [grid.label for grid in spec.grids]
    if len(set(labels)) != len(labels):
        raise SpecError(f"grids need distinct names (give each a name), got {labels!r}")
    for r, rays in enumerate(spec.rays):
        what = f"rays[{r}]"
        for k, d in enumerate(rays.directions):
            _state(d, f"{what}.directions[{k}]")
            if not np.linalg.norm(np.asarray(d, dtype=float)) > 0:
                raise SpecError(f"{what}.directions[{k}] must not be zero, got {d!r}")
        _integer(rays.fan_num, f"{what}.fan_num", minimum=0)
        if rays.fan_num:
            _axes_pair(rays.fan_axes, f"{what}.fan_axes")
        if not rays.directions and not rays.fan_num:
            raise SpecError(f"{what} has no direction (give directions or fan_num > 0)")
        if rays.method not in RAY_METHODS:
            raise SpecError(f"{what}.method must be one of {', '.join(RAY_METHODS)}, got {rays.method!r}")
        if rays.method == "bisection":
            _number(rays.max_radius, f"{what}.max_radius", positive=True)
            _integer(rays.bisection_steps, f"{what}.bisection_steps", minimum=1)
        else:
            if not rays.radii:
                raise SpecError(f"{what}.radii must list radii for method 'grid'")
            for k, radius in enumerate(rays.radii):
                _number(radius, f"{what}.radii[{k}]", positive=True)
            if any(b <= a for a, b in zip(rays.radii, rays.radii[1:], strict=False)):
                raise SpecError(f"{what}.radii must increase, got {rays.radii!r}")
    for s, samples in enumerate(spec.samples):
        _sample_set(samples, f"samples[{s}]")
    for a, axis in enumerate(spec.robustness):
        what = f"robustness[{a}]"
        if axis.field not in ROBUSTNESS_FIELDS:
            raise SpecError(f"{what}.field {axis.field!r} is not one of {', '.join(ROBUSTNESS_FIELDS)}")
        if not axis.values:
            raise SpecError(f"{what}.values must list at least one value")
        for k, v in enumerate(axis.values):
            _number(v, f"{what}.values[{k}]")
        for k, x in enumerate(axis.x0):
            _state(x, f"{what}.x0[{k}]")
        _sample_set(axis.samples, f"{what}.samples")
        if not axis.x0 and not axis.samples.num:
            raise SpecError(f"{what} has no initial state (give x0 or samples.num > 0)")
    if not (spec.grids or spec.rays or spec.samples or spec.robustness):
        raise SpecError("the spec has no axis: give grids, rays, samples or robustness")
    # Every distinct non-x0 scenario, checked as compare would check it.
    for controller, limit, field, value in _variants(spec):
        sc = run_scenario(base, duration=spec.duration, controller=controller, torque_limit=limit, x0=base.x0)
        if field is not None:
            sc = apply_field(sc, field, value)
        try:
            validate(sc)
        except ScenarioError as e:
            where = f" ({field} = {value:g})" if field is not None else ""
            raise SpecError(f"{e}{where}") from None
    return base


def _variants(spec: SweepSpec):
    for limit in spec.torque_limits:
        for controller in spec.controllers:
            yield controller, limit, None, None
            for axis in spec.robustness:
                for value in axis.values:
                    yield controller, limit, axis.field, value


def work_items(spec: SweepSpec) -> list[dict]:
    """The sweep's work, in a fixed order: one dict of plain data per item.

    An item is one run, or one bisection (``bisection_steps`` runs on one ray).
    Keys: ``item`` (its index), ``section`` (grid, ray, sample, robustness),
    ``group`` (index of the grid, ray set, sample set or robustness axis),
    ``i``, ``j`` (grid indices; ray and radius index; sample index; value and
    state index), ``controller``, ``torque_limit`` (N*m), ``x0`` (4 floats),
    ``radius`` (rays, else nan), ``direction`` (4 floats, rays), ``axis_field``
    and ``axis_value`` (robustness, else "" and nan), ``bisection`` (None or
    {"steps", "max_radius"}), ``runs`` (runs the item costs).
    """
    # Each point (a grid cell, a ray, a state) is run for every torque limit and
    # controller next to each other: chunks then mix the controllers, so their
    # cost and the progress line's rate are even through the sweep.
    points: list[dict] = []
    for g, grid in enumerate(spec.grids):
        va, vb = grid.values()
        for i, x in enumerate(va):
            for j, y in enumerate(vb):
                points.append({"section": "grid", "group": g, "i": i, "j": j, "x0": grid.point(x, y)})
    for r, rays in enumerate(spec.rays):
        for i, d in enumerate(rays.unit_directions()):
            direction = [float(v) for v in d]
            if rays.method == "bisection":
                bisection = {"steps": rays.bisection_steps, "max_radius": float(rays.max_radius)}
                points.append(
                    {
                        "section": "ray",
                        "group": r,
                        "i": i,
                        "j": -1,
                        "x0": [0.0] * 4,
                        "direction": direction,
                        "bisection": bisection,
                        "runs": rays.bisection_steps,
                    }
                )
            else:
                for j, radius in enumerate(rays.radii):
                    x0 = [float(radius) * v for v in d]
                    points.append(
                        {
                            "section": "ray",
                            "group": r,
                            "i": i,
                            "j": j,
                            "x0": x0,
                            "radius": float(radius),
                            "direction": direction,
                        }
                    )
    for s, samples in enumerate(spec.samples):
        for i, x0 in enumerate(samples.states()):
            points.append({"section": "sample", "group": s, "i": i, "j": -1, "x0": x0})
    for a, axis in enumerate(spec.robustness):
        states = axis.states()
        for i, value in enumerate(axis.values):
            for j, x0 in enumerate(states):
                points.append(
                    {
                        "section": "robustness",
                        "group": a,
                        "i": i,
                        "j": j,
                        "x0": x0,
                        "axis_field": axis.field,
                        "axis_value": float(value),
                    }
                )
    items: list[dict] = []
    for point in points:
        for limit in spec.torque_limits:
            for controller in spec.controllers:
                item = {
                    "item": len(items),
                    "controller": controller,
                    "torque_limit": float(limit),
                    "radius": math.nan,
                    "direction": [math.nan] * 4,
                    "axis_field": "",
                    "axis_value": math.nan,
                    "bisection": None,
                    "runs": 1,
                }
                item.update(point)
                item["x0"] = [float(v) for v in point["x0"]]
                items.append(item)
    return items


def count_runs(items: list[dict]) -> int:
    """Closed-loop runs the items ask for."""
    return sum(item["runs"] for item in items)
