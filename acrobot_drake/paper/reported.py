"""The paper's reported results (its section 4; docs/paper.md), as data, and how each maps
onto this project's metrics.

Le et al., "A Survey of LQE and MPC Discrete-Control for Acrobot", Robotica &
Management 28-2, 2023. Its physical parameters (Table 1) are missing from the
available text; this project runs the Spong parameters instead, so the numbers
below are a reference for shape and ordering, not values expected to match.
"""

from __future__ import annotations

import dataclasses


@dataclasses.dataclass(frozen=True)
class ReportedQuantity:
    """One row of the paper's results.

    Attributes:
        label: the paper's wording.
        metric: key in the metrics (``settling_time_s`` or ``peak_abs``).
        state: public state name the metric is read for.
        unit: unit of the numbers.
        mpc: the paper's MPC value. lqr: the paper's LQR value.
    """

    label: str
    metric: str
    state: str
    unit: str
    mpc: float
    lqr: float


#: The paper's Figs. 2-5 observations, with the metric each corresponds to.
#: "Settling", "reaches 0", "response time" and "decays to 0" are all read as the
#: 2% settling time; "amplitude" and "peak" as the peak absolute value.
REPORTED: tuple[ReportedQuantity, ...] = (
    ReportedQuantity("q1 settling time", "settling_time_s", "q1", "s", 1.0, 3.0),
    ReportedQuantity("q1 max oscillation amplitude", "peak_abs", "q1", "rad", 0.09, 0.065),
    ReportedQuantity("q1dot reaches 0", "settling_time_s", "q1dot", "s", 1.0, 1.5),
    ReportedQuantity("q2 response time", "settling_time_s", "q2", "s", 1.1, 3.5),
    ReportedQuantity("q2 peak amplitude", "peak_abs", "q2", "rad", 0.59, 0.48),
    ReportedQuantity("q2dot decays to 0", "settling_time_s", "q2dot", "s", 1.0, 2.0),
    ReportedQuantity("q2dot max amplitude", "peak_abs", "q2dot", "rad/s", 4.5, 4.0),
)

#: The paper's experiment (section 4): x0 in public order, dt and duration in s
#: (its figures span 5 s), horizon in steps.
EXPERIMENT = {"x0": (0.02, 0.0, 0.001, 0.01), "dt": 0.01, "horizon": 200, "duration": 5.0}
