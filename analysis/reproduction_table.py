"""Markdown table of a compare run next to the paper's numbers, from its files.

Usage: python analysis/reproduction_table.py [RESULTS_DIR]   (default results/compare)

Reads only RESULTS_DIR/metrics.json and RESULTS_DIR/scenario.yaml, as written by
``python -m acrobot_drake.compare``; re-simulates nothing. The README's
reproduction table is this script's output for the default run.
"""

import json
import sys
from pathlib import Path

from _results import run_on_folder

from acrobot_drake.paper.reported import REPORTED
from acrobot_drake.scenario import load_scenario


def _cell(value) -> str:
    if value is None:
        return "not settled"
    return f"{value:.3g}" if isinstance(value, float) else str(value)


def _settings(name: str, scenario) -> str:
    """``name`` with its horizon and W where its config (as run) has them."""
    config = scenario.controller_configs.get(name)
    shown = [f"{f} {getattr(config, f):g}" for f in ("horizon", "W") if hasattr(config, f)]
    return f"{name} ({', '.join(shown)})" if shown else name


def table(results: Path) -> str:
    metrics = json.loads((results / "metrics.json").read_text())
    scenario = load_scenario(results / "scenario.yaml")
    names = list(metrics)
    lines = [
        f"Scenario `{scenario.name}`, {scenario.duration:g} s, dt = {scenario.dt:g} s; "
        + "; ".join(_settings(name, scenario) for name in names)
        + ".",
        "",
        "| quantity | paper MPC | paper LQR | " + " | ".join(f"`{n}`" for n in names) + " |",
        "|---|---|---|" + "---|" * len(names),
    ]
    for q in REPORTED:
        cells = [_cell(metrics[n][q.metric][q.state]) for n in names]
        lines.append(f"| {q.label} ({q.unit}) | {_cell(q.mpc)} | {_cell(q.lqr)} | " + " | ".join(cells) + " |")
    extra = [
        ("max abs u (N·m)", lambda m: m["max_abs_u"]),
        ("cost Σ xᵀQx + R u²", lambda m: m["cost"]),
        ("‖x(5 s)‖", lambda m: m["final_state_norm"]),
        ("fallbacks", lambda m: m["fallbacks"]),
    ]
    for label, get in extra:
        lines.append(f"| {label} | – | – | " + " | ".join(_cell(get(metrics[n])) for n in names) + " |")
    return "\n".join(lines)


def main(argv: list[str]) -> int:
    return run_on_folder(argv, needs="metrics.json", prog="reproduction_table", report=table)


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
