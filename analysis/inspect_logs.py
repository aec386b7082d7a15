"""Read a compare results folder's logs and print what the README quotes about them.

Usage: python analysis/inspect_logs.py [RESULTS_DIR]   (default results/compare)

For each controller's CSV: the torque's extremes and the intervals during which
it sat at the scenario's torque limit, and the extremes of q2. For each pair of
controllers: the largest difference between their logs. Reads only the CSVs and
scenario.yaml; re-simulates nothing.
"""

import itertools
import math
import sys
from pathlib import Path

import numpy as np
from _results import run_on_folder

from acrobot_drake.results.logs import read_csv
from acrobot_drake.scenario import load_scenario
from acrobot_drake.state import PUBLIC_STATE_NAMES


def saturation_intervals(t: np.ndarray, u: np.ndarray, level: float, dt: float) -> list[tuple[float, float]]:
    """Maximal intervals [t_start, t_end) on which u == level, to 1e-6 N*m (an
    interior-point solver lands within ~1e-9 relative of an active bound)."""
    at = np.abs(u - level) <= 1e-6
    intervals, start = [], None
    for k, flag in enumerate(at):
        if flag and start is None:
            start = t[k]
        if not flag and start is not None:
            intervals.append((float(start), float(t[k])))
            start = None
    if start is not None:
        intervals.append((float(start), float(t[-1] + dt)))
    return intervals


def report(results: Path) -> str:
    scenario = load_scenario(results / "scenario.yaml")
    logs = {name: read_csv(results / f"{name}.csv") for name in scenario.controllers}
    limit, dt = scenario.torque_limit, scenario.dt
    lines = [f"{results}: scenario {scenario.name!r}, torque limit {limit:g} N*m"]
    for name, log in logs.items():
        lines.append(
            f"{name}: u in [{log['u'].min():.4g}, {log['u'].max():.4g}] N*m, "
            f"q2 in [{log['q2'].min():.4g}, {log['q2'].max():.4g}] rad"
        )
        if math.isfinite(limit):
            for level in (limit, -limit):
                spans = saturation_intervals(log["t"], log["u"], level, dt)
                text = ", ".join(f"[{a:.2f}, {b:.2f}) s" for a, b in spans) or "never"
                lines.append(f"  at u = {level:+g} N*m: {text}")
    for a, b in itertools.combinations(logs, 2):
        du = np.abs(logs[a]["u"] - logs[b]["u"]).max()
        dx = max(np.abs(logs[a][s] - logs[b][s]).max() for s in PUBLIC_STATE_NAMES)
        lines.append(f"{a} vs {b}: max |du| = {du:.3g} N*m, max |dx| = {dx:.3g} (rad or rad/s)")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    return run_on_folder(argv, needs="scenario.yaml", prog="inspect_logs", report=report)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
