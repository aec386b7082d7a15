"""What a request costs, estimated from the validated scenario before anything is built.

Every tool calls :func:`check_budget` after validation: a request beyond a
limit below is refused with one line naming the value and the limit (exit 2),
unless the user passes ``--force``, which lifts the limits and prints the
estimate instead. The limits are generous for this problem (a 5 s run is 500
steps, the MPC's horizon is 200) and keep a typo (``--dt 1e-9``, ``--horizon
1000000``) from hanging a machine or swapping it to death.

Limits:
    MAX_STEPS: control steps per run (duration / dt).
    MAX_HORIZON: the horizon of any controller instance that has one, steps.
    MAX_MEMORY_BYTES: the dense matrices one controller instance builds
        (its kind's ``memory_bytes`` estimate).
    MAX_FRAMES: frames of an animation (duration * fps).
"""

from __future__ import annotations

import dataclasses
import sys

from acrobot_drake.checks import ScenarioError
from acrobot_drake.controllers import resolve

MAX_STEPS = 1_000_000
MAX_HORIZON = 2_000
MAX_MEMORY_BYTES = 2 * 1024**3
MAX_FRAMES = 20_000


@dataclasses.dataclass(frozen=True)
class Cost:
    """One estimated quantity of a request and its limit."""

    what: str
    value: float
    limit: float
    unit: str

    @property
    def over(self) -> bool:
        return self.value > self.limit

    def text(self) -> str:
        return f"{self.what} = {self.value:.4g} {self.unit} (limit {self.limit:.4g})"


def estimate(scenario, *, frames: float | None = None) -> list[Cost]:
    """The costs of running every controller instance of a validated scenario once
    (and of an animation of ``frames`` frames, if given)."""
    costs = [Cost("steps per run (duration / dt)", scenario.duration / scenario.dt, MAX_STEPS, "steps")]
    for name in scenario.controllers:
        kind, config = resolve(name, scenario.controller_configs)
        horizon = getattr(config, "horizon", None)
        if horizon is not None:
            costs.append(Cost(f"controller_configs.{name}.horizon", horizon, MAX_HORIZON, "steps"))
        if kind.memory_bytes is not None:
            costs.append(
                Cost(f"memory of {name}", kind.memory_bytes(config, scenario=scenario), MAX_MEMORY_BYTES, "bytes")
            )
    if frames is not None:
        costs.append(Cost("animation frames (duration * fps)", frames, MAX_FRAMES, "frames"))
    return costs


def check_budget(costs: list[Cost], *, force: bool, prog: str) -> None:
    """Raises ScenarioError naming the first cost over its limit, unless ``force``
    (then every cost over its limit is printed to stderr and the run goes on)."""
    over = [c for c in costs if c.over]
    if not over:
        return
    if not force:
        raise ScenarioError(f"{over[0].text()}: too much work for one request; --force runs it anyway")
    for c in over:
        print(f"{prog}: --force: {c.text()}", file=sys.stderr, flush=True)
