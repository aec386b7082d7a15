"""The closed loop and its features: plant, controller, motor, delay, sensors, estimator, disturbances, model error.

:mod:`acrobot_drake.loop.closed_loop` composes them; each feature module owns
its scenario fields (config dataclasses), their validation and its wiring
(:class:`acrobot_drake.loop.bus.LoopFeature`).
"""

from acrobot_drake.loop.closed_loop import (
    FEATURES,
    BuiltLoop,
    ClosedLoop,
    Trajectory,
    add_closed_loop,
    build,
    print_progress,
    read_trajectory,
    run,
    simulate,
)
from acrobot_drake.loop.watchdog import RUNAWAY_SPEED, STOP_REASONS

__all__ = [
    "FEATURES",
    "RUNAWAY_SPEED",
    "STOP_REASONS",
    "BuiltLoop",
    "ClosedLoop",
    "Trajectory",
    "add_closed_loop",
    "build",
    "print_progress",
    "read_trajectory",
    "run",
    "simulate",
]
