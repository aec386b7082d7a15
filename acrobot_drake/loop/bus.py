"""What the closed loop's features plug into: the bus of ports being composed, and named signals.

:func:`acrobot_drake.loop.closed_loop.add_closed_loop` adds the plant, the
public-state converter and the controller, opens a :class:`LoopBus` on them and
hands it to every :class:`LoopFeature` in turn. A feature adds its systems and
moves the ends of the two chains it sits on:

- the actuation chain starts at the controller's ``u``; ``bus.command`` is its
  current end (a computation delay, then the motor, extend it); what is left at
  ``bus.command`` drives the plant's actuation input;
- the observation chain starts at the true public state; ``bus.feedback`` is its
  current end (encoders and a Kalman filter replace it); what is left there
  feeds the controller's ``x``.

It may also add a generalized force (``bus.forces``) and logged signals
(``bus.signals``). Nothing in the closed loop asks which features exist.
"""

import dataclasses

from pydrake.systems.framework import DiagramBuilder, OutputPort


@dataclasses.dataclass(frozen=True)
class Signal:
    """A logged signal: one VectorLogSink sampling ``port`` every control period.

    Attributes:
        name: its key in :attr:`acrobot_drake.loop.Trajectory.signals`.
        port: the output port logged.
        columns: its CSV column names, one per element, or () to keep it out
            of the CSV (still in the trajectory).
        held: True for a value held as discrete state by its system (then the
            logger's sample k+1 holds what the update at t_k computed, and the
            trajectory's row k is that sample); False for a value computed from
            the state before t_k's updates (row k is sample k).
    """

    name: str
    port: OutputPort
    columns: tuple[str, ...] = ()
    held: bool = False


@dataclasses.dataclass
class LoopBus:
    """The ports the features compose, and the systems they added (by name).

    Attributes:
        builder: the DiagramBuilder being filled.
        plant: the simulated MultibodyPlant. scene_graph: its SceneGraph.
        controller: the controller system.
        dt: control period, s.
        state: the true public state [q1, q1dot, q2, q2dot], angles wrapped.
        command: the end of the actuation chain (torque, N*m).
        feedback: the end of the observation chain (what the controller sees).
        applied: the torque the plant receives, once the motor is wired.
        forces: generalized forces [shoulder, elbow] (N*m) on the plant.
        signals: logged signals, in CSV column order.
        systems: every added system by name (tests and tools read them).
    """

    builder: DiagramBuilder
    plant: object
    scene_graph: object
    controller: object
    dt: float
    state: OutputPort
    command: OutputPort
    feedback: OutputPort
    applied: OutputPort | None = None
    forces: list[OutputPort] = dataclasses.field(default_factory=list)
    signals: list[Signal] = dataclasses.field(default_factory=list)
    systems: dict[str, object] = dataclasses.field(default_factory=dict)

    def add(self, name: str, system):
        """Adds ``system`` to the builder under ``name`` and keeps its handle."""
        self.builder.AddSystem(system)
        system.set_name(name)
        self.systems[name] = system
        return system


class LoopFeature:
    """A piece of the closed loop that a scenario can switch on and configure.

    A feature owns its scenario fields (``fields``: their config dataclasses
    live in its module), their validation, and its wiring. The default methods
    do nothing, so a feature overrides only what it needs.
    """

    #: Scenario fields this feature owns (documentation and the docs' table).
    fields: tuple[str, ...] = ()

    def validate(self, scenario) -> None:
        """Raises :class:`acrobot_drake.checks.ScenarioError` naming the bad field."""

    def wire(self, bus: LoopBus, scenario) -> None:
        """Adds this feature's systems to ``bus.builder`` and moves the bus's ports."""

    def configure(self, bus: LoopBus, root_context, scenario) -> None:
        """Sets what the feature changes in a fresh diagram Context (before a run)."""
