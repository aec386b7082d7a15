"""The run's stopping rule, checked once per control period inside the diagram.

A run ends early when the controller has lost the acrobot: a joint speed
beyond ``RUNAWAY_SPEED`` (then an unbounded torque chasing it would make the
integrator's steps ever smaller). The check is a periodic publish event at the
control period, in C++'s event loop, rather than a Python monitor called at
every integrator step (about 8 per period at the default accuracy); the
simulator's status says why it stopped, so no state outside the Context
records it.
"""

import numpy as np
from pydrake.systems.framework import EventStatus, LeafSystem

#: A run stops when a joint speed exceeds this, rad/s: the controller has lost the
#: acrobot (the passive fall from upright peaks near 20 rad/s), and an unbounded
#: torque chasing it would make the integrator's steps ever smaller.
RUNAWAY_SPEED = 100.0

#: The start of the message of a runaway stop (``SimulatorStatus.message()``).
RUNAWAY_MESSAGE = "runaway"


class Watchdog(LeafSystem):
    """Ends the simulation at the first control sample t_k with a joint speed over RUNAWAY_SPEED.

    Ports:
        input ``x`` (4): the true public state [q1, q1dot, q2, q2dot], rad and rad/s.
    """

    def __init__(self, *, dt: float):
        super().__init__()
        self._x = self.DeclareVectorInputPort("x", 4)
        self.DeclarePeriodicPublishEvent(period_sec=float(dt), offset_sec=0.0, publish=self._check)

    def _check(self, context):
        x = self._x.Eval(context)
        if abs(x[1]) > RUNAWAY_SPEED or abs(x[3]) > RUNAWAY_SPEED or not np.all(np.isfinite(x)):
            return EventStatus.ReachedTermination(
                self, f"{RUNAWAY_MESSAGE}: a joint speed exceeds {RUNAWAY_SPEED:g} rad/s"
            )
        return EventStatus.Succeeded()
