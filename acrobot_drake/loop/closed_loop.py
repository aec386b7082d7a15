"""The closed loop: plant, controller, the scenario's loop features and the loggers.

:func:`add_closed_loop` wires any controller into a ``DiagramBuilder``: the
plant (MultibodyPlant + SceneGraph, continuous), the public-state converter,
the controller, then every loop feature of :data:`FEATURES` in order (each
decides from the scenario whether and how it takes part), then one
VectorLogSink per named signal. :func:`build` makes the diagram once;
:func:`run` simulates it from a fresh Context (so one diagram can be run many
times, each run from the same state); :func:`simulate` does both.

Diagram (bracketed parts only when the scenario asks for them)::

    plant state (Drake order) --> PublicStateConverter --x--> controller.x
                                 [--x--> AngleEncoders --y--> KalmanFilterSystem --x_hat--> controller.x]
    controller.u --[ZeroOrderHold: computation delay]--> Saturation (+-torque_limit) --> plant actuation
                                                             (and --> KalmanFilterSystem.u)
    [DisturbanceTorques --> plant applied_generalized_force]
    loggers (period dt): x, u (applied), solve_time, fallback [, x_hat, y]

Logging order: a periodic publish at t_k runs before the discrete updates at
t_k, so the state logger's sample k is x(t_k), while the loggers of values held
as discrete state (the torque) hold at sample k+1 the value for [t_k, t_{k+1}).
:func:`read_trajectory` undoes that shift once, per :class:`Signal`. The
estimate and the reading are computed from the state before t_k's updates,
exactly as the controller's update at t_k reads them, so their sample k is the
one used at t_k (no shift).
"""

import dataclasses
import math
import sys
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import ResetIntegratorFromFlags, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import Adder, LogVectorOutput

from acrobot_drake.controllers.base import DiscreteController
from acrobot_drake.loop.bus import LoopBus, LoopFeature, Signal
from acrobot_drake.loop.delay import ComputationDelay
from acrobot_drake.loop.disturbances import Disturbances
from acrobot_drake.loop.estimator import OutputFeedback
from acrobot_drake.loop.model_error import ModelError
from acrobot_drake.loop.motor import Motor
from acrobot_drake.loop.watchdog import STOP_REASONS, Stopping
from acrobot_drake.plant import add_plant_with_scene_graph, set_public_state
from acrobot_drake.state import PUBLIC_STATE_NAMES, PublicStateConverter

#: The loop features, in wiring order: the actuation chain (delay, then the
#: motor, whose output the filter needs), the external forces, the
#: observation chain, the plant's parameters. Adding a feature is one module
#: and one entry here.
FEATURES: tuple[LoopFeature, ...] = (
    ComputationDelay(),
    Motor(),
    Disturbances(),
    OutputFeedback(),
    ModelError(),
    Stopping(),
)


@dataclasses.dataclass
class ClosedLoop:
    """Handles to what :func:`add_closed_loop` added.

    Attributes:
        plant, scene_graph, controller: the simulated plant, its SceneGraph and the controller.
        systems: every system a feature added, by name (``motor_saturation``,
            ``computation_delay``, ``encoders``, ``kalman_filter``, ``disturbances``).
        signals: the logged signals, in CSV order.
        loggers: signal name -> its VectorLogSink.
        bus: the composed bus (for features' ``configure``).
    """

    plant: object
    scene_graph: object
    controller: DiscreteController
    systems: dict[str, object]
    signals: list[Signal]
    loggers: dict[str, object]
    bus: LoopBus

    def system(self, name: str):
        """The system a feature added under ``name``, or None."""
        return self.systems.get(name)


def add_closed_loop(*, builder: DiagramBuilder, controller: DiscreteController, scenario) -> ClosedLoop:
    """Adds the plant, the converter, ``controller``, the scenario's loop features and the loggers.

    Args:
        builder: an unbuilt DiagramBuilder.
        controller: any :class:`DiscreteController`; its period sets the loggers'.
        scenario: a validated scenario; its fields switch the features on.

    Returns:
        Handles to every added system (add more before ``builder.Build()``).
    """
    dt = controller.period
    plant, scene_graph = add_plant_with_scene_graph(builder)
    converter = builder.AddSystem(PublicStateConverter())
    converter.set_name("public_state")
    builder.AddSystem(controller)
    builder.Connect(plant.get_state_output_port(), converter.get_input_port())
    state = converter.get_output_port()
    bus = LoopBus(
        builder=builder,
        plant=plant,
        scene_graph=scene_graph,
        controller=controller,
        dt=dt,
        state=state,
        command=controller.GetOutputPort("u"),
        feedback=state,
        signals=[Signal("x", state, PUBLIC_STATE_NAMES)],
    )
    bus.systems["public_state"] = converter
    for feature in FEATURES:
        feature.wire(bus, scenario)
    builder.Connect(bus.command, plant.get_actuation_input_port())
    builder.Connect(bus.feedback, controller.get_input_port())
    if len(bus.forces) == 1:
        builder.Connect(bus.forces[0], plant.get_applied_generalized_force_input_port())
    elif bus.forces:
        adder = bus.add("generalized_forces", Adder(len(bus.forces), 2))
        for i, port in enumerate(bus.forces):
            builder.Connect(port, adder.get_input_port(i))
        builder.Connect(adder.get_output_port(), plant.get_applied_generalized_force_input_port())
    bus.signals.append(Signal("solve_time", controller.GetOutputPort("solve_time"), held=True))
    bus.signals.append(Signal("fallback", controller.GetOutputPort("fallback"), held=True))
    for name, columns in getattr(controller, "logged_outputs", ()):
        bus.signals.append(Signal(name, controller.GetOutputPort(name), tuple(columns), held=True))
    loggers = {}
    for signal in bus.signals:
        logger = LogVectorOutput(signal.port, builder, publish_period=dt)
        logger.set_name(f"{signal.name}_logger")
        loggers[signal.name] = logger
    return ClosedLoop(
        plant=plant,
        scene_graph=scene_graph,
        controller=controller,
        systems=bus.systems,
        signals=bus.signals,
        loggers=loggers,
        bus=bus,
    )


@dataclasses.dataclass
class Trajectory:
    """The logged closed-loop run of one controller, one row per control step.

    Attributes:
        controller: the controller's name.
        t: (K,) sample times t_k = k dt, s.
        x: (K, 4) public state at t_k, rad and rad/s.
        u: (K,) torque the plant received on [t_k, t_k + dt) (after the motor's
            saturation and any computation delay), N*m.
        x_final: (4,) public state at the end time K dt.
        signals: every logged signal by name, row k the value of step k:
            ``solve_time`` (K,) wall-clock time of the controller's update, s;
            ``fallback`` (K,) 1.0 where the controller used its fallback;
            ``x_hat`` (K, 4) and ``y`` (K, 2) when a Kalman filter ran; and
            what else a feature or controller logs.
        columns: signal name -> its CSV columns (() for none).
        stopped_at: None, or the time (s) the run was stopped early (then K
            is the number of steps completed and x_final the state at K dt).
        stop_reason: None, or why: ``runaway`` (a joint speed exceeded
            ``RUNAWAY_SPEED``), ``lost`` or ``balanced`` (the early-stop rules,
            :mod:`acrobot_drake.loop.watchdog`).
    """

    controller: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    x_final: np.ndarray
    signals: dict[str, np.ndarray] = dataclasses.field(default_factory=dict)
    columns: dict[str, tuple[str, ...]] = dataclasses.field(default_factory=dict)
    stopped_at: float | None = None
    stop_reason: str | None = None

    @property
    def solve_time(self) -> np.ndarray:
        """(K,) wall-clock time of the controller's update at t_k, s."""
        return self.signals["solve_time"]

    @property
    def fallback(self) -> np.ndarray:
        """(K,) True where the update at t_k used the controller's fallback."""
        return self.signals["fallback"] > 0.5

    @property
    def x_hat(self) -> np.ndarray | None:
        """(K, 4) the estimate the controller used at t_k, or None (true state fed back)."""
        return self.signals.get("x_hat")

    @property
    def y(self) -> np.ndarray | None:
        """(K, 2) the encoder reading [q1, q2] the filter used at t_k, rad, or None."""
        return self.signals.get("y")

    def csv_columns(self) -> tuple[list[str], np.ndarray]:
        """(header, (K, C) data): t, then each signal's CSV columns in order."""
        header, data = ["t"], [self.t[:, None]]
        for name, columns in self.columns.items():
            if columns:
                value = self.x if name == "x" else self.u if name == "u" else self.signals[name]
                header += list(columns)
                data.append(value.reshape(self.t.size, -1))
        return header, np.hstack(data)


def read_trajectory(loop: ClosedLoop, diagram_context, *, num_steps: int | None) -> Trajectory:
    """Reads the loggers of a finished run back into a :class:`Trajectory`.

    Args:
        num_steps: the number of control steps run; None for a run stopped
            early (then as many as the state log holds).

    Raises:
        RuntimeError: the logs do not hold one sample per period (a wiring or
            timing bug, never silently accepted).
    """
    dt = loop.controller.period
    logs = {}
    for name, logger in loop.loggers.items():
        log = logger.FindLog(diagram_context)
        logs[name] = (np.asarray(log.sample_times()), np.asarray(log.data()))
    times, states = logs["x"]
    if num_steps is None:
        num_steps = times.size - 1
    expected = dt * np.arange(num_steps + 1)
    if times.shape != expected.shape or not np.allclose(times, expected, rtol=0.0, atol=1e-9 * max(1.0, dt)):
        raise RuntimeError(f"state log has {times.size} samples, expected {num_steps + 1} at t = k*{dt}")
    values = {}
    for signal in loop.signals:
        t_log, data = logs[signal.name]
        if t_log.shape != expected.shape:
            raise RuntimeError(f"{signal.name} log has {t_log.size} samples, expected {num_steps + 1}")
        # A held value's sample k+1 is what the update at t_k computed.
        rows = data[:, 1:] if signal.held else data[:, :-1]
        values[signal.name] = rows[0].copy() if rows.shape[0] == 1 else rows.T.copy()
    x, u = values.pop("x"), values.pop("u")
    return Trajectory(
        controller=loop.controller.get_name(),
        t=expected[:-1],
        x=x,
        u=u,
        x_final=states[:, -1].copy(),
        signals=values,
        columns={signal.name: signal.columns for signal in loop.signals},
    )


@dataclasses.dataclass
class BuiltLoop:
    """A closed-loop diagram built once, to be run from fresh Contexts (:func:`run`)."""

    diagram: object
    loop: ClosedLoop
    scenario: object


def build(*, scenario, controller: DiscreteController, meldis_lcm=None) -> BuiltLoop:
    """Builds the closed-loop diagram of one controller for a validated scenario.

    Args:
        controller: a fresh controller of that scenario
            (:func:`acrobot_drake.controllers.make_controller`); a Drake system
            belongs to one diagram.
        meldis_lcm: a ``DrakeLcm`` to publish the scene on for Meldis, or None.
    """
    builder = DiagramBuilder()
    loop = add_closed_loop(builder=builder, controller=controller, scenario=scenario)
    if meldis_lcm is not None:
        from pydrake.geometry import DrakeVisualizer

        DrakeVisualizer.AddToBuilder(builder=builder, scene_graph=loop.scene_graph, lcm=meldis_lcm)
    return BuiltLoop(diagram=builder.Build(), loop=loop, scenario=scenario)


def structure(scenario):
    """The part of a scenario a built diagram is made of: the scenario with its
    per-run values (:data:`PER_RUN_FIELDS`, set in a fresh Context by
    :func:`run`) replaced by their defaults."""
    defaults = type(scenario)()
    estimator = dataclasses.replace(scenario.estimator, initial_estimate=defaults.estimator.initial_estimate)
    return dataclasses.replace(
        scenario, **{field: getattr(defaults, field) for field in PER_RUN_FIELDS}, estimator=estimator
    )


#: Scenario values one built diagram can run with, each set in the run's fresh
#: Context (besides ``estimator.initial_estimate``): the start, the noise seed,
#: the simulated plant's parameters, and the labels.
PER_RUN_FIELDS: tuple[str, ...] = ("name", "description", "x0", "seed", "model_error")


def run(
    built: BuiltLoop,
    *,
    scenario=None,
    x0: np.ndarray | None = None,
    realtime_rate: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Simulates a built loop from a fresh Context: every run starts from the
    same controller, filter and noise state, whatever ran before.

    Args:
        scenario: this run's scenario (validated), which may differ from the
            one built only in :data:`PER_RUN_FIELDS` and the filter's initial
            estimate; the built one by default.
        x0: initial public state (4,), rad and rad/s; the scenario's by default.
        realtime_rate: target real-time rate (0 = as fast as possible).
        progress: called with the fraction of simulated time done, every 10%.

    Returns:
        The logged trajectory, ``scenario.num_steps`` rows, or fewer if the run
        was stopped early (``stopped_at`` and ``stop_reason`` are then set).

    Raises:
        ValueError: ``scenario`` differs from the built one in more than its
            per-run values.
    """
    loop, diagram = built.loop, built.diagram
    if scenario is None:
        scenario = built.scenario
    elif structure(scenario) != structure(built.scenario):
        raise ValueError("this run's scenario differs from the built diagram's beyond its per-run values")
    context = diagram.CreateDefaultContext()
    for feature in FEATURES:
        feature.configure(loop.bus, context, scenario)
    plant_context = loop.plant.GetMyMutableContextFromRoot(context)
    set_public_state(loop.plant, plant_context, scenario.x0_array if x0 is None else np.asarray(x0, dtype=float))
    simulator = Simulator(diagram, context)
    simulator.set_target_realtime_rate(realtime_rate)
    if scenario.integrator != "runge_kutta3":  # the Simulator's own default, kept as it is
        ResetIntegratorFromFlags(simulator, scheme=scenario.integrator, max_step_size=scenario.dt)
    simulator.get_mutable_integrator().set_target_accuracy(scenario.integrator_accuracy)
    num_steps = scenario.num_steps
    simulator.Initialize()
    # Ten legs ending on control samples (where the integrator stops anyway
    # for the periodic events, so the legs change no step), progress between.
    marks = sorted({round(num_steps * i / 10) for i in range(1, 11)})
    for i, mark in enumerate(marks, start=1):
        status = simulator.AdvanceTo(mark * scenario.dt)
        if status.reason() == status.ReturnReason.kReachedTerminationCondition:
            trajectory = read_trajectory(loop, context, num_steps=None)
            trajectory.stopped_at = float(context.get_time())
            reason = status.message().split(":")[0]
            trajectory.stop_reason = reason if reason in STOP_REASONS else "runaway"
            return trajectory
        if progress is not None:
            progress(i / len(marks))
    return read_trajectory(loop, context, num_steps=num_steps)


def simulate(
    *,
    scenario,
    controller: DiscreteController,
    meldis_lcm=None,
    realtime_rate: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Builds the closed loop of one controller and runs it once from the scenario's x0.

    Args:
        scenario: a validated scenario.
        controller: a fresh controller of that scenario.
        meldis_lcm, realtime_rate, progress: as :func:`build` and :func:`run`.
    """
    return run(
        build(scenario=scenario, controller=controller, meldis_lcm=meldis_lcm),
        realtime_rate=realtime_rate,
        progress=progress,
    )


def print_progress(label: str) -> Callable[[float], None]:
    """A progress callback printing ``label: 40%`` lines to stderr."""

    def report(fraction: float) -> None:
        print(f"  {label}: {math.floor(fraction * 100 + 0.5):3d}% of simulated time", file=sys.stderr, flush=True)

    return report
