"""How LQR and MPC fare across the shipped scenarios: ``python -m acrobot_drake.scenarios_table``.

Runs every shipped scenario (``compare --list-scenarios``) with its own
controllers, exactly as ``compare --scenario NAME --out DIR/NAME`` would, writes
each one's results folder into ``DIR`` (default ``results/scenarios``), and
prints one Markdown table, also written to ``DIR/table.md``. The README's
cross-scenario table is this command's output.

Exit status: 0 on success, 2 for bad input (one line on stderr), 1 if a run fails.
"""

from __future__ import annotations

import sys
from pathlib import Path

from acrobot_drake.cli import OneLineParser
from acrobot_drake.comparison import Comparison, run_comparison
from acrobot_drake.loop import RUNAWAY_SPEED
from acrobot_drake.results.metrics import SUCCESS_BAND_RAD, SUCCESS_WINDOW_S
from acrobot_drake.results.writer import write_results
from acrobot_drake.scenario import ScenarioError, load_scenario, named_scenarios
from acrobot_drake.state import PUBLIC_STATE_NAMES

DEFAULT_OUT = Path("results") / "scenarios"


def _cell(value) -> str:
    if value is None:
        return "–"
    if isinstance(value, bool):
        return "yes" if value else "**no**"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def format_table(comparisons: dict[str, Comparison]) -> str:
    """One Markdown row per (scenario, controller)."""
    lines = [
        f"Balanced: |q1|, |q2| <= {SUCCESS_BAND_RAD:g} rad over the last {SUCCESS_WINDOW_S:g} s. "
        "At limit: share of steps with |u| at the torque limit. RMS: x - x̂ over the run, where a Kalman filter ran. "
        f"A run is stopped when a joint exceeds {RUNAWAY_SPEED:g} rad/s.",
        "",
        "| scenario | controller | balanced | max \\|u\\| (N·m) | at limit (%) | cost Σ xᵀQx + R u² | ‖x(T)‖ "
        "| fallbacks | " + " | ".join(f"RMS {s} − est." for s in PUBLIC_STATE_NAMES) + " |",
        "|---|---|---|---|---|---|---|---|" + "---|" * len(PUBLIC_STATE_NAMES),
    ]
    for scenario_name, comparison in comparisons.items():
        for controller, m in comparison.metrics.items():
            rms = m.get("estimation_rms", {})
            cells = [
                f"`{scenario_name}`",
                f"`{controller}`",
                _cell(m["success"]) if m.get("stopped_at_s") is None else f"**no** (stopped {m['stopped_at_s']:.2f} s)",
                _cell(m["max_abs_u"]),
                f"{100 * m['torque_limit_fraction']:.1f}",
                _cell(m["cost"]),
                _cell(m["final_state_norm"]),
                str(m["fallbacks"]),
                *[_cell(rms.get(s)) for s in PUBLIC_STATE_NAMES],
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    shipped = sorted(named_scenarios())
    parser = OneLineParser(
        prog="python -m acrobot_drake.scenarios_table",
        description="Run every shipped scenario with its controllers and print one Markdown table of the results.",
        epilog=f"Shipped scenarios: {', '.join(shipped)}. Writes DIR/<scenario>/ (as compare does) and DIR/table.md.",
    )
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})"
    )
    parser.add_argument(
        "--scenarios",
        metavar="LIST",
        help="comma-separated subset of the shipped scenarios (default: all, in the order paper, then by name)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip each scenario's PNG figures")
    args = parser.parse_args(argv)
    prog = parser.prog
    names = [n.strip() for n in args.scenarios.split(",") if n.strip()] if args.scenarios else shipped
    unknown = [n for n in names if n not in shipped]
    if unknown or not names:
        print(f"{prog}: error: unknown scenario(s) {unknown!r}; choose from {', '.join(shipped)}", file=sys.stderr)
        return 2
    if not args.scenarios and "paper" in names:
        names = ["paper", *[n for n in names if n != "paper"]]
    comparisons = {}
    for name in names:
        print(f"scenario {name}", file=sys.stderr, flush=True)
        try:
            comparisons[name] = run_comparison(scenario=load_scenario(name), progress=False)
        except ScenarioError as e:
            print(f"{prog}: error: scenario {name!r}: {e}", file=sys.stderr)
            return 2
        except Exception as e:
            print(f"{prog}: error: scenario {name!r} failed: {type(e).__name__}: {e}", file=sys.stderr)
            return 1
    table = format_table(comparisons)
    try:
        for name, comparison in comparisons.items():
            write_results(comparison, args.out / name, plots=not args.no_plots)
        (args.out / "table.md").write_text(table + "\n")
    except Exception as e:
        print(f"{prog}: error: cannot write results to {str(args.out)!r}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(table)
    return 0


if __name__ == "__main__":
    sys.exit(main())
