"""The run's stopping rules, checked once per control period inside the diagram.

A run always ends early when the controller has lost the acrobot for good: a
joint speed beyond ``RUNAWAY_SPEED`` (an unbounded torque chasing it would
make the integrator's steps ever smaller). With ``early_stop.enabled`` (what a
sweep of thousands of runs wants; ``compare`` leaves it off) it also ends

- *lost*: once |q1| or |q2| (wrapped) exceeds ``early_stop.lost_angle``, a
  bound stated per study (a balancing controller does not come back from
  there; a swing-up does, so it is a setting, not a constant);
- *balanced*: once the true state is inside a set proven invariant for the
  controller and its limit, ``{x : x^T P x <= rho}``, given as data
  (``early_stop.balanced_P``, ``balanced_rho``; e.g. the SOS certificate of
  the clipped LQR, :mod:`acrobot_drake.roa`), from where the run is known to
  end balanced.

The checks are a periodic publish event at the control period, in Drake's
event loop (not a Python monitor at every integrator step, about 8 per
period); the simulator's status message says which rule stopped the run, so
nothing outside the Context records it.
"""

import dataclasses
import math

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

from acrobot_drake.checks import ScenarioError, check_bool, check_positive
from acrobot_drake.loop.bus import LoopBus, LoopFeature

#: A run stops when a joint speed exceeds this, rad/s: the controller has lost the
#: acrobot (the passive fall from upright peaks near 20 rad/s), and an unbounded
#: torque chasing it would make the integrator's steps ever smaller.
RUNAWAY_SPEED = 100.0

#: Why a run stopped early: the first word of the simulator's status message.
STOP_REASONS: tuple[str, ...] = ("runaway", "lost", "balanced")


@dataclasses.dataclass
class EarlyStopConfig:
    """Ending a run as soon as its outcome is known (the runaway stop is always on).

    Attributes:
        enabled: apply the two rules below.
        lost_angle: rad; the run is lost once |q1| or |q2| exceeds it
            (``.inf``: never).
        balanced_P: (4, 4) symmetric positive definite, public order; with
            ``balanced_rho`` the set {x^T P x <= rho} proven invariant for the
            controller and its limit; empty for none.
        balanced_rho: the level of that set (dimensionless, > 0).
    """

    enabled: bool = False
    lost_angle: float = math.inf
    balanced_P: list[list[float]] = dataclasses.field(default_factory=list)
    balanced_rho: float = 0.0


class Watchdog(LeafSystem):
    """Ends the simulation at the first control sample t_k where a stopping rule holds.

    Ports:
        input ``x`` (4): the true public state [q1, q1dot, q2, q2dot], angles
            wrapped, rad and rad/s.
    """

    def __init__(self, *, dt: float, lost_angle: float = math.inf, P: np.ndarray | None = None, rho: float = 0.0):
        super().__init__()
        self._x = self.DeclareVectorInputPort("x", 4)
        self._lost = float(lost_angle)
        self._P = None if P is None else np.asarray(P, dtype=float)
        self._rho = float(rho)
        self.DeclarePeriodicPublishEvent(period_sec=float(dt), offset_sec=0.0, publish=self._check)

    def _check(self, context):
        x = self._x.Eval(context)
        if not (abs(x[1]) <= RUNAWAY_SPEED and abs(x[3]) <= RUNAWAY_SPEED):
            return EventStatus.ReachedTermination(self, f"runaway: a joint speed exceeds {RUNAWAY_SPEED:g} rad/s")
        if abs(x[0]) > self._lost or abs(x[2]) > self._lost:
            return EventStatus.ReachedTermination(self, f"lost: an angle exceeds {self._lost:g} rad")
        if self._P is not None and float(x @ self._P @ x) <= self._rho:
            return EventStatus.ReachedTermination(self, "balanced: inside the proven invariant set")
        return EventStatus.Succeeded()


class Stopping(LoopFeature):
    """Scenario field ``early_stop`` (and the runaway stop, always on)."""

    fields = ("early_stop",)

    def validate(self, scenario) -> None:
        cfg = scenario.early_stop
        check_bool(cfg.enabled, "early_stop.enabled")
        check_positive(cfg.lost_angle, "early_stop.lost_angle (rad)", allow_inf=True)
        if cfg.balanced_P:
            try:
                P = np.asarray(cfg.balanced_P, dtype=float)
            except (TypeError, ValueError):
                raise ScenarioError(f"early_stop.balanced_P must be a 4x4 matrix, got {cfg.balanced_P!r}") from None
            if P.shape != (4, 4) or not np.all(np.isfinite(P)) or not np.allclose(P, P.T, rtol=1e-12, atol=0.0):
                raise ScenarioError(
                    f"early_stop.balanced_P must be a finite symmetric 4x4 matrix, got {cfg.balanced_P!r}"
                )
            if np.linalg.eigvalsh(P).min() <= 0:
                raise ScenarioError("early_stop.balanced_P must be positive definite")
            check_positive(cfg.balanced_rho, "early_stop.balanced_rho")

    def wire(self, bus: LoopBus, scenario) -> None:
        cfg = scenario.early_stop
        on = cfg.enabled
        watchdog = bus.add(
            "watchdog",
            Watchdog(
                dt=bus.dt,
                lost_angle=cfg.lost_angle if on else math.inf,
                P=np.asarray(cfg.balanced_P, dtype=float) if on and cfg.balanced_P else None,
                rho=cfg.balanced_rho,
            ),
        )
        bus.builder.Connect(bus.state, watchdog.get_input_port())
