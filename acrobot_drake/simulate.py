"""The closed loop: plant, sensors, estimator, controller, motor and loggers.

One function, :func:`add_closed_loop`, wires any controller into a
``DiagramBuilder``; :func:`simulate` builds, runs and reads back the logs. The
path is the same for every controller.

Diagram (bracketed parts only when the scenario asks for them)::

    plant (MultibodyPlant + SceneGraph, continuous)
      state (Drake order) --> PublicStateConverter --x--> controller.x
                                 [--x--> AngleEncoders --y--> KalmanFilterSystem --x_hat--> controller.x]
    controller.u --[ZeroOrderHold: one period of computation delay]--> Saturation (+-torque_limit)
                 --> plant actuation (and KalmanFilterSystem.u: the filter predicts with the applied torque)
    [DisturbanceTorques --> plant applied_generalized_force]
    loggers (VectorLogSink, period dt): x, applied u, controller.solve_time,
                                        controller.fallback [, x_hat, y]

Every controller meets the same motor: the Saturation system, whatever the
controller itself does about the limit.

Logging order (FINDINGS.md): a periodic publish at t_k runs before the discrete
updates at t_k, so the state logger's sample k is x(t_k), while the loggers of
values held as discrete state (the torque) hold at sample k+1 the value for
[t_k, t_{k+1}). :func:`simulate` undoes that shift once, here. The estimate and
the reading are computed from the state before t_k's updates, exactly as the
controller's update at t_k reads them, so their sample k is the one used at t_k
(no shift).
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput, Saturation, ZeroOrderHold

from acrobot_drake.controllers import DiscreteController
from acrobot_drake.disturbances import DisturbanceTorques
from acrobot_drake.estimator import KalmanFilterSystem, design_kalman
from acrobot_drake.model_error import apply_model_error
from acrobot_drake.plant import add_plant_with_scene_graph, set_public_state
from acrobot_drake.scenario import DisturbanceConfig, Scenario
from acrobot_drake.sensors import AngleEncoders
from acrobot_drake.state import PublicStateConverter

#: A run stops when a joint speed exceeds this, rad/s: the controller has lost the
#: acrobot (the passive fall from upright peaks near 20 rad/s), and an unbounded
#: torque chasing it would make the integrator's steps ever smaller.
RUNAWAY_SPEED = 100.0


@dataclasses.dataclass
class ClosedLoop:
    """Handles to the systems :func:`add_closed_loop` added."""

    plant: object
    scene_graph: object
    converter: PublicStateConverter
    controller: DiscreteController
    state_logger: object
    u_logger: object
    solve_time_logger: object
    fallback_logger: object
    saturation: object = None
    delay: object = None
    encoders: AngleEncoders | None = None
    estimator: KalmanFilterSystem | None = None
    disturbance: DisturbanceTorques | None = None
    x_hat_logger: object = None
    y_logger: object = None


def add_closed_loop(
    *, builder: DiagramBuilder, controller: DiscreteController, scenario: Scenario | None = None
) -> ClosedLoop:
    """Adds the plant, the converter, ``controller``, the motor and the loggers to ``builder``.

    Args:
        builder: an unbuilt DiagramBuilder.
        controller: any :class:`DiscreteController`; its period sets the loggers',
            its design the filter's linear model (and the motor's torque limit
            when no scenario is given).
        scenario: sets the motor's torque limit and adds the scenario's
            encoders and Kalman filter, computation delay and disturbances (model error is a context setting, see
            :func:`simulate`); None for full state feedback and no delay or
            disturbance. The encoder noise is drawn from a Generator seeded
            with ``scenario.seed``, new for each call.

    Returns:
        Handles to every added system (add more before ``builder.Build()``).
    """
    dt = controller.period
    plant, scene_graph = add_plant_with_scene_graph(builder)
    converter = builder.AddSystem(PublicStateConverter())
    converter.set_name("public_state")
    builder.AddSystem(controller)
    builder.Connect(plant.get_state_output_port(), converter.get_input_port())

    # The motor: every controller's torque passes the same saturation.
    limit = float(scenario.torque_limit if scenario is not None else controller.design.torque_limit)
    saturation = builder.AddSystem(Saturation(np.array([-limit]), np.array([limit])))
    saturation.set_name("motor_saturation")
    delay = None
    if scenario is not None and scenario.computation_delay:
        # Samples u at t_k before the controller's update at t_k, i.e. the
        # torque computed at t_{k-1}, and holds it on [t_k, t_{k+1}).
        delay = builder.AddSystem(ZeroOrderHold(period_sec=dt, vector_size=1, offset_sec=0.0))
        delay.set_name("computation_delay")
        builder.Connect(controller.GetOutputPort("u"), delay.get_input_port())
        builder.Connect(delay.get_output_port(), saturation.get_input_port())
    else:
        builder.Connect(controller.GetOutputPort("u"), saturation.get_input_port())
    builder.Connect(saturation.get_output_port(), plant.get_actuation_input_port())

    encoders = estimator = None
    if scenario is not None and scenario.estimator.enabled:
        sensors, cfg = scenario.sensors, scenario.estimator
        encoders = builder.AddSystem(
            AngleEncoders(
                dt=dt,
                counts_per_revolution=sensors.counts_per_revolution,
                noise_std=sensors.noise_std,
                delay_steps=sensors.delay_steps,
                rng=np.random.default_rng(scenario.seed),
            )
        )
        encoders.set_name("encoders")
        kalman = design_kalman(
            model=controller.design.model,
            process_noise_std=np.asarray(cfg.process_noise_std, dtype=float),
            measurement_noise_std=np.asarray(cfg.measurement_noise_std, dtype=float),
            delay_steps=sensors.delay_steps,
        )
        estimator = builder.AddSystem(
            KalmanFilterSystem(design=kalman, dt=dt, initial_estimate=np.asarray(cfg.initial_estimate, dtype=float))
        )
        estimator.set_name("kalman_filter")
        builder.Connect(converter.get_output_port(), encoders.get_input_port())
        builder.Connect(encoders.GetOutputPort("y"), estimator.GetInputPort("y"))
        builder.Connect(saturation.get_output_port(), estimator.GetInputPort("u"))
        builder.Connect(estimator.GetOutputPort("x_hat"), controller.get_input_port())
    else:
        builder.Connect(converter.get_output_port(), controller.get_input_port())

    disturbance = None
    if scenario is not None and scenario.disturbances != DisturbanceConfig():
        disturbance = builder.AddSystem(DisturbanceTorques(config=scenario.disturbances, dt=dt))
        disturbance.set_name("disturbances")
        builder.Connect(disturbance.get_output_port(), plant.get_applied_generalized_force_input_port())

    loggers = {}
    ports = [
        ("state", converter.get_output_port()),
        ("u", saturation.get_output_port()),
        ("solve_time", controller.GetOutputPort("solve_time")),
        ("fallback", controller.GetOutputPort("fallback")),
    ]
    if estimator is not None:
        ports += [("x_hat", estimator.GetOutputPort("x_hat")), ("y", encoders.GetOutputPort("y"))]
    for name, port in ports:
        logger = LogVectorOutput(port, builder, publish_period=dt)
        logger.set_name(f"{name}_logger")
        loggers[name] = logger
    return ClosedLoop(
        plant=plant,
        scene_graph=scene_graph,
        converter=converter,
        controller=controller,
        state_logger=loggers["state"],
        u_logger=loggers["u"],
        solve_time_logger=loggers["solve_time"],
        fallback_logger=loggers["fallback"],
        saturation=saturation,
        delay=delay,
        encoders=encoders,
        estimator=estimator,
        disturbance=disturbance,
        x_hat_logger=loggers.get("x_hat"),
        y_logger=loggers.get("y"),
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
        solve_time: (K,) wall-clock time of the controller's update at t_k, s.
        fallback: (K,) True where the update at t_k fell back to saturated LQR.
        x_final: (4,) public state at the end time K dt.
        x_hat: (K, 4) the Kalman filter's estimate the controller used at t_k,
            or None when the controller saw the true state.
        y: (K, 2) the encoder reading [q1, q2] the filter used at t_k, rad, or None.
        stopped_at: None, or the time (s) the run was stopped because a joint
            speed exceeded ``RUNAWAY_SPEED`` (the controller lost the acrobot);
            then K is the number of steps completed and x_final the state at K dt.
    """

    controller: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    solve_time: np.ndarray
    fallback: np.ndarray
    x_final: np.ndarray
    x_hat: np.ndarray | None = None
    y: np.ndarray | None = None
    stopped_at: float | None = None


def read_trajectory(loop: ClosedLoop, diagram_context, *, num_steps: int | None) -> Trajectory:
    """Reads the loggers of a finished run back into a :class:`Trajectory`.

    Args:
        num_steps: the number of control steps run; None for a run stopped
            early (then as many as the state log holds).

    Raises:
        RuntimeError: the logs do not hold one sample per period (a wiring or
            timing bug, never silently accepted).
    """

    def log_of(logger):
        log = logger.FindLog(diagram_context)
        return np.asarray(log.sample_times()), np.asarray(log.data())

    dt = loop.controller.period
    times, states = log_of(loop.state_logger)
    if num_steps is None:
        num_steps = times.size - 1
    expected = dt * np.arange(num_steps + 1)
    if times.shape != expected.shape or not np.allclose(times, expected, rtol=0.0, atol=1e-9 * max(1.0, dt)):
        raise RuntimeError(f"state log has {times.size} samples, expected {num_steps + 1} at t = k*{dt}")
    shifted = {}
    for name, logger in (
        ("u", loop.u_logger),
        ("solve_time", loop.solve_time_logger),
        ("fallback", loop.fallback_logger),
    ):
        t_log, data = log_of(logger)
        if t_log.shape != expected.shape:
            raise RuntimeError(f"{name} log has {t_log.size} samples, expected {num_steps + 1}")
        # Sample k+1 holds what the update at t_k computed (see module docstring).
        shifted[name] = data[0, 1:]
    unshifted = {}
    for name, logger in (("x_hat", loop.x_hat_logger), ("y", loop.y_logger)):
        if logger is None:
            unshifted[name] = None
            continue
        t_log, data = log_of(logger)
        if t_log.shape != expected.shape:
            raise RuntimeError(f"{name} log has {t_log.size} samples, expected {num_steps + 1}")
        unshifted[name] = data[:, :-1].T.copy()
    return Trajectory(
        controller=loop.controller.get_name(),
        t=expected[:-1],
        x=states[:, :-1].T.copy(),
        u=shifted["u"].copy(),
        solve_time=shifted["solve_time"].copy(),
        fallback=shifted["fallback"] > 0.5,
        x_final=states[:, -1].copy(),
        x_hat=unshifted["x_hat"],
        y=unshifted["y"],
    )


def simulate(
    *,
    scenario: Scenario,
    controller: DiscreteController,
    meldis_lcm=None,
    realtime_rate: float = 0.0,
    progress: Callable[[float], None] | None = None,
) -> Trajectory:
    """Runs one controller on the nonlinear plant from the scenario's x0.

    The scenario's encoders, filter, motor, delays and disturbances are wired by
    :func:`add_closed_loop`; its model error is applied to the plant's context here.

    Args:
        scenario: a validated scenario.
        controller: a fresh controller of that scenario
            (:func:`acrobot_drake.controllers.make_controller`); a Drake system
            belongs to one diagram, so each run needs its own.
        meldis_lcm: a ``DrakeLcm`` to publish the scene on for Meldis, or None.
        realtime_rate: target real-time rate (0 = as fast as possible).
        progress: called with the fraction of simulated time done, every 10%.

    Returns:
        The logged trajectory, ``scenario.num_steps`` rows, or fewer if the run
        was stopped because the acrobot ran away (``stopped_at`` is then set).
    """
    builder = DiagramBuilder()
    loop = add_closed_loop(builder=builder, controller=controller, scenario=scenario)
    if meldis_lcm is not None:
        from pydrake.geometry import DrakeVisualizer

        DrakeVisualizer.AddToBuilder(builder=builder, scene_graph=loop.scene_graph, lcm=meldis_lcm)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(scenario.integrator_accuracy)
    context = simulator.get_mutable_context()
    plant_context = loop.plant.GetMyMutableContextFromRoot(context)
    apply_model_error(loop.plant, plant_context, scenario.model_error)
    set_public_state(loop.plant, plant_context, scenario.x0_array)
    num_steps = scenario.num_steps
    end_time = num_steps * scenario.dt
    next_mark = [0.1]
    stopped = []

    def monitor(root_context):
        if progress is not None:
            done = root_context.get_time() / end_time
            while done + 1e-12 >= next_mark[0] and next_mark[0] <= 1.0 + 1e-9:
                progress(next_mark[0])
                next_mark[0] += 0.1
        speeds = loop.plant.GetVelocities(loop.plant.GetMyContextFromRoot(root_context))
        if not np.all(np.abs(speeds) <= RUNAWAY_SPEED):
            stopped.append(root_context.get_time())
            return EventStatus.ReachedTermination(diagram, f"a joint speed exceeds {RUNAWAY_SPEED:g} rad/s")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(end_time)
    if stopped:
        trajectory = read_trajectory(loop, context, num_steps=None)
        trajectory.stopped_at = float(stopped[0])
        return trajectory
    return read_trajectory(loop, context, num_steps=num_steps)


def print_progress(label: str) -> Callable[[float], None]:
    """A progress callback printing ``label: 40%`` lines to stderr."""

    def report(fraction: float) -> None:
        print(f"  {label}: {math.floor(fraction * 100 + 0.5):3d}% of simulated time", file=sys.stderr, flush=True)

    return report
