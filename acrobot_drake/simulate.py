"""The closed loop: plant, public-state converter, controller and loggers.

One function, :func:`add_closed_loop`, wires any controller into a
``DiagramBuilder``; :func:`simulate` builds, runs and reads back the logs. The
path is the same for every controller.

Diagram::

    plant (MultibodyPlant + SceneGraph, continuous)
      state (Drake order) --> PublicStateConverter --x--> controller --u--> plant actuation
    loggers (VectorLogSink, period dt): converter.x, controller.u,
                                        controller.solve_time, controller.fallback

Logging order (FINDINGS.md): a periodic publish at t_k runs before the
controller's discrete update at t_k, so the state logger's sample k is x(t_k),
while the controller-output loggers' sample k+1 is the value computed at t_k
(held on [t_k, t_{k+1})). :func:`simulate` undoes that shift once, here.
"""

from __future__ import annotations

import dataclasses
import math
import sys
from collections.abc import Callable

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from acrobot_drake.controllers import DiscreteController
from acrobot_drake.plant import add_plant_with_scene_graph, set_public_state
from acrobot_drake.scenario import Scenario
from acrobot_drake.state import PublicStateConverter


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


def add_closed_loop(*, builder: DiagramBuilder, controller: DiscreteController) -> ClosedLoop:
    """Adds the plant, the converter, ``controller`` and the loggers to ``builder``.

    Args:
        builder: an unbuilt DiagramBuilder.
        controller: any :class:`DiscreteController`; its period sets the loggers'.

    Returns:
        Handles to every added system (add more before ``builder.Build()``).
    """
    plant, scene_graph = add_plant_with_scene_graph(builder)
    converter = builder.AddSystem(PublicStateConverter())
    converter.set_name("public_state")
    builder.AddSystem(controller)
    builder.Connect(plant.get_state_output_port(), converter.get_input_port())
    builder.Connect(converter.get_output_port(), controller.get_input_port())
    builder.Connect(controller.GetOutputPort("u"), plant.get_actuation_input_port())
    dt = controller.period
    loggers = {}
    for name, port in (
        ("state", converter.get_output_port()),
        ("u", controller.GetOutputPort("u")),
        ("solve_time", controller.GetOutputPort("solve_time")),
        ("fallback", controller.GetOutputPort("fallback")),
    ):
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
    )


@dataclasses.dataclass
class Trajectory:
    """The logged closed-loop run of one controller, one row per control step.

    Attributes:
        controller: the controller's name.
        t: (K,) sample times t_k = k dt, s.
        x: (K, 4) public state at t_k, rad and rad/s.
        u: (K,) torque applied on [t_k, t_k + dt), N*m.
        solve_time: (K,) wall-clock time of the controller's update at t_k, s.
        fallback: (K,) True where the update at t_k fell back to saturated LQR.
        x_final: (4,) public state at the end time K dt.
    """

    controller: str
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray
    solve_time: np.ndarray
    fallback: np.ndarray
    x_final: np.ndarray


def read_trajectory(loop: ClosedLoop, diagram_context, *, num_steps: int) -> Trajectory:
    """Reads the loggers of a finished run back into a :class:`Trajectory`.

    Raises:
        RuntimeError: the logs do not hold one sample per period (a wiring or
            timing bug, never silently accepted).
    """

    def log_of(logger):
        log = logger.FindLog(diagram_context)
        return np.asarray(log.sample_times()), np.asarray(log.data())

    dt = loop.controller.period
    times, states = log_of(loop.state_logger)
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
    return Trajectory(
        controller=loop.controller.get_name(),
        t=expected[:-1],
        x=states[:, :-1].T.copy(),
        u=shifted["u"].copy(),
        solve_time=shifted["solve_time"].copy(),
        fallback=shifted["fallback"] > 0.5,
        x_final=states[:, -1].copy(),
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

    Args:
        scenario: a validated scenario.
        controller: a fresh controller of that scenario
            (:func:`acrobot_drake.controllers.make_controller`); a Drake system
            belongs to one diagram, so each run needs its own.
        meldis_lcm: a ``DrakeLcm`` to publish the scene on for Meldis, or None.
        realtime_rate: target real-time rate (0 = as fast as possible).
        progress: called with the fraction of simulated time done, every 10%.

    Returns:
        The logged trajectory, ``scenario.num_steps`` rows.
    """
    builder = DiagramBuilder()
    loop = add_closed_loop(builder=builder, controller=controller)
    if meldis_lcm is not None:
        from pydrake.geometry import DrakeVisualizer

        DrakeVisualizer.AddToBuilder(builder=builder, scene_graph=loop.scene_graph, lcm=meldis_lcm)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    simulator.set_target_realtime_rate(realtime_rate)
    integrator = simulator.get_mutable_integrator()
    integrator.set_target_accuracy(scenario.integrator_accuracy)
    context = simulator.get_mutable_context()
    set_public_state(loop.plant, loop.plant.GetMyMutableContextFromRoot(context), scenario.x0_array)
    num_steps = scenario.num_steps
    end_time = num_steps * scenario.dt
    if progress is not None:
        next_mark = [0.1]

        def monitor(root_context):
            done = root_context.get_time() / end_time
            while done + 1e-12 >= next_mark[0] and next_mark[0] <= 1.0 + 1e-9:
                progress(next_mark[0])
                next_mark[0] += 0.1

        simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(end_time)
    return read_trajectory(loop, context, num_steps=num_steps)


def print_progress(label: str) -> Callable[[float], None]:
    """A progress callback printing ``label: 40%`` lines to stderr."""

    def report(fraction: float) -> None:
        print(f"  {label}: {math.floor(fraction * 100 + 0.5):3d}% of simulated time", file=sys.stderr, flush=True)

    return report
