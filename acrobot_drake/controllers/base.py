"""The sample-and-hold machinery every controller shares, and what a controller kind declares.

Every controller is a :class:`DiscreteController`, a Drake LeafSystem that
samples its input every ``dt`` seconds (offset 0, so the first sample is at
t = 0), computes a torque, and holds it as discrete state until the next sample
(zero-order hold). The closed loop (:mod:`acrobot_drake.loop`) wires any of
them the same way; nothing there asks which controller it is.

Ports (all controllers):
    input ``x`` (4): public state [q1, q1dot, q2, q2dot], rad and rad/s.
    output ``u`` (1): the held elbow torque, N*m.
    output ``solve_time`` (1): wall-clock time of the last update, s.
    output ``fallback`` (1): 1.0 if the last update used the controller's own
        fallback policy instead of its answer (what that policy is, is the
        controller's business: the MPC applies the saturated LQR).

The outputs are discrete state, so they have no direct feedthrough (no
algebraic loop) and a logger sampling at t_k reads the values computed at
t_{k-1} (Drake publishes before the discrete update at the same instant).

Anything a controller carries from one step to the next (a warm start, a
previous plan, a mode) is discrete or abstract state of the system, so a fresh
Context starts every run from the same state: one diagram simulated twice
gives the same logs.
"""

import dataclasses
import time
from collections.abc import Callable

import numpy as np
from pydrake.systems.framework import LeafSystem


@dataclasses.dataclass(frozen=True)
class Step:
    """What one control step computed.

    Attributes:
        u: the torque to hold on [t_k, t_{k+1}), N*m (finite).
        fallback: True if ``u`` comes from the controller's fallback policy.
    """

    u: float
    fallback: bool = False


class DiscreteController(LeafSystem):
    """Base class: sample x at t_k, call :meth:`_compute`, hold its torque.

    Subclasses implement ``_compute(context, x, discrete_state) -> Step``; they
    read their own memory from ``context`` and write the next step's into
    ``discrete_state`` (discrete state they declared). A torque that is not
    finite is a bug of the subclass and raises, never reaches the plant.

    Attributes:
        solves_optimisation: True for controllers whose step is an optimisation
            (their solve times are reported).
    """

    solves_optimisation: bool = False

    def __init__(self, *, dt: float):
        """
        Args:
            dt: control period, s.
        """
        super().__init__()
        if not (dt > 0 and np.isfinite(dt)):
            raise ValueError(f"dt must be a finite positive period in s, got {dt!r}")
        self._dt = float(dt)
        self._x_port = self.DeclareVectorInputPort("x", 4)
        self._u_index = self.DeclareDiscreteState(1)
        self._time_index = self.DeclareDiscreteState(1)
        self._fallback_index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("u", self._u_index)
        self.DeclareStateOutputPort("solve_time", self._time_index)
        self.DeclareStateOutputPort("fallback", self._fallback_index)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)

    @property
    def period(self) -> float:
        """Control period dt, s."""
        return self._dt

    def _compute(self, context, x: np.ndarray, discrete_state) -> Step:
        raise NotImplementedError

    def _update(self, context, discrete_state) -> None:
        x = np.asarray(self._x_port.Eval(context), dtype=float)
        start = time.perf_counter()
        step = self._compute(context, x, discrete_state)
        elapsed = time.perf_counter() - start
        if not np.isfinite(step.u):
            raise RuntimeError(f"controller {self.get_name()!r} computed a non-finite torque {step.u!r} at x = {x}")
        discrete_state.get_mutable_vector(self._u_index).SetAtIndex(0, float(step.u))
        discrete_state.get_mutable_vector(self._time_index).SetAtIndex(0, elapsed)
        discrete_state.get_mutable_vector(self._fallback_index).SetAtIndex(0, 1.0 if step.fallback else 0.0)


@dataclasses.dataclass(frozen=True)
class ControllerKind:
    """Everything the tools need to know about one kind of controller.

    A module under :mod:`acrobot_drake.controllers` defines its config
    dataclass (the scenario's typed settings, its YAML tag is the class name),
    its controller system and one ``KIND = ControllerKind(...)``; the registry
    (:data:`acrobot_drake.controllers.KINDS`) lists the kinds.

    Attributes:
        name: the kind's name, also the name of its default instance
            (``--controllers mpc`` runs the kind ``mpc`` with its defaults).
        config: the config dataclass; every field has a default.
        build: ``build(config, *, design, scenario) -> DiscreteController``;
            ``design`` is the scenario's linear model and DLQR
            (:class:`acrobot_drake.design.Design`), which a controller may ignore.
        description: one line for ``--help`` and the docs.
        validate: ``validate(config, *, scenario, label)`` raising
            :class:`acrobot_drake.checks.ScenarioError` naming ``label.field``.
        describe: ``describe(config, *, design, scenario) -> str``, the
            controller's line in the report's header (what it is, as run).
        color, linestyle: its curves in every figure (matplotlib names).
        memory_bytes: ``memory_bytes(config, *, scenario) -> float``, the dense
            matrices an instance builds (checked against
            :data:`acrobot_drake.budget.MAX_MEMORY_BYTES` before it is built),
            or None for a kind that builds nothing large.

        invariant_set: ``invariant_set(config, *, design, scenario) -> (P, rho)
            | None``: a set {x^T P x <= rho} proven invariant for an instance
            at the scenario's torque limit, from which it balances (a sweep
            stops a run once inside it), or None (the default) where none is
            proven.

    A config module must not use ``from __future__ import annotations``:
    Drake's typed YAML loader reads the config's annotations at run time.
    """

    name: str
    config: type
    build: Callable[..., DiscreteController]
    description: str
    validate: Callable[..., None]
    describe: Callable[..., str]
    color: str
    linestyle: str = "-"
    memory_bytes: Callable[..., float] | None = None
    invariant_set: Callable[..., tuple | None] | None = None
