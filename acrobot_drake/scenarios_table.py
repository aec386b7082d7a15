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

from acrobot_drake.budget import check_budget, estimate
from acrobot_drake.cli import OneLineParser, output_folder, run_tool
from acrobot_drake.comparison import Comparison, run_comparison
from acrobot_drake.loop import RUNAWAY_SPEED
from acrobot_drake.results.metrics import SUCCESS_BAND_RAD, SUCCESS_WINDOW_S
from acrobot_drake.results.writer import check_output_folder, replace_folder, write_results_into
from acrobot_drake.scenario import ScenarioError, load_scenario, named_scenarios, validate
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
                _cell(m["success"])
                if m.get("stopped_at_s") is None
                else f"{_cell(m['success'])} ({m['stop_reason']} at {m['stopped_at_s']:.2f} s)",
                _cell(m["max_abs_u"]),
                f"{100 * m['torque_limit_fraction']:.1f}",
                _cell(m["cost"]),
                _cell(m["final_state_norm"]),
                str(m["fallbacks"]),
                *[_cell(rms.get(s)) for s in PUBLIC_STATE_NAMES],
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


#: The file that marks a folder as a scenarios_table result.
TABLE_SIGNATURE = "table.md"


def main(argv: list[str] | None = None) -> int:
    shipped = sorted(named_scenarios())
    parser = OneLineParser(
        prog="python -m acrobot_drake.scenarios_table",
        description="Run every shipped scenario with its controllers and print one Markdown table of the results.",
        epilog=f"Shipped scenarios: {', '.join(shipped)}. Writes DIR/<scenario>/ (as compare does) and DIR/table.md; "
        "DIR is replaced as a whole, as a set, once every scenario ran.",
    )
    parser.add_argument(
        "--out",
        type=output_folder,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output folder (default {DEFAULT_OUT}); new, empty or an earlier table",
    )
    parser.add_argument(
        "--scenarios",
        metavar="LIST",
        help="comma-separated subset of the shipped scenarios, each once (default: all, in the order paper, then "
        "by name)",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip each scenario's PNG figures")
    args = parser.parse_args(argv)
    prog = parser.prog
    try:
        names = _scenario_names(args.scenarios, shipped)
        check_output_folder(args.out, signature=TABLE_SIGNATURE)
        scenarios = {name: validate(load_scenario(name)) for name in names}
        for scenario in scenarios.values():
            check_budget(estimate(scenario), force=False, prog=prog)
    except ScenarioError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    comparisons = {}
    for name, scenario in scenarios.items():
        print(f"scenario {name}", file=sys.stderr, flush=True)
        try:
            comparisons[name] = run_comparison(scenario=scenario, progress=False)
        except ScenarioError as e:
            print(f"{prog}: error: scenario {name!r}: {e}", file=sys.stderr)
            return 2
        except Exception as e:
            print(
                f"{prog}: error: scenario {name!r} failed, nothing was changed: {type(e).__name__}: {e}",
                file=sys.stderr,
            )
            return 1
    table = format_table(comparisons)

    def fill(folder: Path) -> None:
        for name, comparison in comparisons.items():
            (folder / name).mkdir()
            write_results_into(comparison, folder / name, plots=not args.no_plots)
        (folder / TABLE_SIGNATURE).write_text(table + "\n")

    try:
        replace_folder(args.out, fill, signature=TABLE_SIGNATURE)
    except Exception as e:
        print(
            f"{prog}: error: cannot write results to {str(args.out)!r} (nothing was changed): {type(e).__name__}: {e}",
            file=sys.stderr,
        )
        return 1
    print(table)
    return 0


def _scenario_names(text: str | None, shipped: list[str]) -> list[str]:
    if text is None:
        return ["paper", *[n for n in shipped if n != "paper"]] if "paper" in shipped else shipped
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise ScenarioError(f"--scenarios names no scenario: {text!r}; choose from {', '.join(shipped)}")
    unknown = [n for n in names if n not in shipped]
    if unknown:
        raise ScenarioError(f"--scenarios: unknown scenario(s) {', '.join(unknown)}; choose from {', '.join(shipped)}")
    twice = sorted({n for n in names if names.count(n) > 1})
    if twice:
        raise ScenarioError(f"--scenarios lists {', '.join(twice)} more than once")
    return names


if __name__ == "__main__":
    sys.exit(run_tool(main, prog="python -m acrobot_drake.scenarios_table"))
