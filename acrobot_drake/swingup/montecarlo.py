"""Seeded perturbed hanging starts through the project's loop: ``python -m acrobot_drake.swingup.montecarlo``.

For every controller instance of the scenario (default: the shipped ``swing-up``,
``swingup_lqr`` and ``swingup_mpc``), builds its closed-loop diagram once
(:func:`acrobot_drake.loop.build`) and runs it from a fresh Context for each of
``--starts`` starts x0 = [pi, 0, 0, 0] + N(0, std^2) per coordinate
(:func:`acrobot_drake.swingup.starts.perturbed_starts`, seeded by ``--seed``), run i
with the scenario's noise seed + i (so with encoders every start meets its own noise).
It prints, per instance, the share of starts balanced at the end of the run
(:func:`acrobot_drake.results.metrics.balanced`: |q1|, |q2| <= 0.1 rad over the
last second and at the end; within the scenario's duration, 30 s for swing-up),
the distribution of the swing-up times (``first_mode_change_s``: the first entry
into the hand-off set, from the logged mode) over the balanced starts, how many
never handed off, and the peak |u|. ``--verbose`` prints one line per start; progress goes to stderr
about every 10 s. ``--csv FILE`` writes one row per instance and start, ``--png FILE`` the share of
starts handed off and balanced by each time (one curve per instance); both are written only once every
run has finished, through a temporary file, so a failed or interrupted run leaves no half-written file.

The scenario options are the shared ones (``--scenario``, ``--scenario-text``,
``--torque-limit``, ...), so the robustness axes run the same way, e.g.
``--scenario-text '{model_error: {...}}'``. Exit status 2 for bad input (one line).
"""

from __future__ import annotations

import dataclasses
import sys
import time
from pathlib import Path

import numpy as np

from acrobot_drake.budget import check_budget, estimate
from acrobot_drake.checks import ScenarioError
from acrobot_drake.cli import OneLineParser, add_scenario_arguments, run_tool, scenario_from_args

_PERCENTILE_LABELS = ("min", "p10", "p25", "median", "p75", "p90", "max")

#: The scenario run when --scenario is not given.
DEFAULT_SCENARIO = "swing-up"


@dataclasses.dataclass(frozen=True)
class StartOutcome:
    """One start's run.

    Attributes:
        x0: (4,) the start, rad and rad/s. balanced: ended balanced (metrics.balanced).
        swing_up_s: first logged time with mode != 0, s, or None (never handed off).
        mode_changes: steps at which the mode changed. peak_abs_u: max |u|, N*m.
        stop_reason: None, or why the run stopped early (``runaway``, ...).
        fallbacks: steps at which the controller applied its fallback policy (the logged ``fallback``).
    """

    x0: tuple
    balanced: bool
    swing_up_s: float | None
    mode_changes: int
    peak_abs_u: float
    stop_reason: str | None
    fallbacks: int = 0


def run_starts(scenario, name: str, starts: np.ndarray, progress=None) -> list[StartOutcome]:
    """Runs one built diagram of instance ``name`` of a validated scenario from each start (K, 4).

    ``progress``, if given, is called as ``progress(done, total, balanced_so_far)`` after each start.
    """
    from acrobot_drake.comparison import prepare
    from acrobot_drake.loop import build, run
    from acrobot_drake.results.metrics import balanced, mode_metrics

    scenario = dataclasses.replace(scenario, controllers=[name])
    scenario, _, controllers = prepare(scenario)
    built = build(scenario=scenario, controller=controllers[name])
    outcomes = []
    for i, x0 in enumerate(starts):
        this = dataclasses.replace(scenario, x0=[float(v) for v in x0], seed=scenario.seed + i)
        trajectory = run(built, scenario=this)
        modes = mode_metrics(trajectory) if "mode" in trajectory.signals else {}
        outcomes.append(
            StartOutcome(
                x0=tuple(float(v) for v in x0),
                balanced=bool(balanced(trajectory, dt=scenario.dt)),
                swing_up_s=modes.get("first_mode_change_s"),
                mode_changes=int(modes.get("mode_changes", 0)),
                peak_abs_u=float(np.abs(trajectory.u).max()),
                stop_reason=trajectory.stop_reason,
                fallbacks=int(np.count_nonzero(trajectory.signals["fallback"]))
                if "fallback" in trajectory.signals
                else 0,
            )
        )
        if progress is not None:
            progress(i + 1, len(starts), sum(o.balanced for o in outcomes))
    return outcomes


def _stderr_progress(name: str):
    """A progress callback writing one line to stderr about every 10 s of wall time, and at the end."""
    last = [time.perf_counter()]

    def report(done: int, total: int, balanced_so_far: int) -> None:
        now = time.perf_counter()
        if done == total or now - last[0] >= 10.0:
            last[0] = now
            print(f"{name}: {done}/{total} starts run, {balanced_so_far} balanced", file=sys.stderr, flush=True)

    return report


def summary(outcomes: list[StartOutcome]) -> str:
    """Share balanced and the swing-up time distribution over the balanced starts, as text."""
    n = len(outcomes)
    ok = [o for o in outcomes if o.balanced]
    times = np.array([o.swing_up_s for o in ok if o.swing_up_s is not None])
    never = sum(o.swing_up_s is None for o in outcomes)
    lines = [f"balanced: {len(ok)}/{n} ({100.0 * len(ok) / n:.1f}%); never handed off: {never}/{n}"]
    if times.size:
        q = np.percentile(times, [0, 10, 25, 50, 75, 90, 100])  # the labels below
        lines.append(
            "swing-up time over balanced starts, s: "
            + ", ".join(f"{label} {v:.2f}" for label, v in zip(_PERCENTILE_LABELS, q, strict=True))
        )
    lines.append(
        f"peak |u| {max(o.peak_abs_u for o in outcomes):.3f} N*m; "
        f"runs with more than one mode change: {sum(o.mode_changes > 1 for o in outcomes)}; "
        f"fallback steps: {sum(o.fallbacks for o in outcomes)}"
    )
    return "\n".join(lines)


CSV_COLUMNS = (
    "instance",
    "start",
    "q1_0",
    "q1dot_0",
    "q2_0",
    "q2dot_0",
    "balanced",
    "swing_up_s",
    "mode_changes",
    "peak_abs_u",
    "stop_reason",
    "fallbacks",
)


def write_csv(path, results: dict[str, list[StartOutcome]]) -> None:
    """One row per instance and start (columns :data:`CSV_COLUMNS`; swing_up_s empty if never handed off)."""
    import csv

    from acrobot_drake.results.writer import atomic_path

    with atomic_path(path) as tmp, open(tmp, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(CSV_COLUMNS)
        for name, outcomes in results.items():
            for i, o in enumerate(outcomes):
                entry = "" if o.swing_up_s is None else f"{o.swing_up_s:.2f}"
                writer.writerow(
                    [name, i, *(f"{v:.9g}" for v in o.x0), int(o.balanced), entry, o.mode_changes]
                    + [f"{o.peak_abs_u:.6g}", o.stop_reason or "", o.fallbacks]
                )


def draw(path, results: dict[str, list[StartOutcome]], *, title: str, duration: float) -> None:
    """The share of starts handed off, and handed off and balanced at the end, by each time (s)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from acrobot_drake.results.writer import atomic_path

    fig, ax = plt.subplots(figsize=(7.0, 4.2), constrained_layout=True)
    grid = np.linspace(0.0, duration, 601)
    for name, outcomes in results.items():
        n = len(outcomes)
        entered = np.array([o.swing_up_s for o in outcomes if o.swing_up_s is not None])
        ok = np.array([o.swing_up_s for o in outcomes if o.swing_up_s is not None and o.balanced])
        (line,) = ax.step(grid, [(ok <= t).sum() / n for t in grid], where="post", label=f"{name}: balanced")
        ax.step(
            grid,
            [(entered <= t).sum() / n for t in grid],
            where="post",
            linestyle=":",
            color=line.get_color(),
            label=f"{name}: handed off",
        )
        if ok.size:
            ax.axvline(np.median(ok), color=line.get_color(), linewidth=0.8, alpha=0.5)
    ax.axhline(0.95, color="grey", linewidth=0.8, linestyle="--", label="95%")
    ax.set_xlabel("time of the hand-off (first entry into the proven set), s")
    ax.set_ylabel("share of the starts")
    ax.set_xlim(0.0, duration)
    ax.set_ylim(0.0, 1.02)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title(title, fontsize=9)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=120, format="png")
    plt.close(fig)


def build_parser():
    parser = OneLineParser(
        prog="python -m acrobot_drake.swingup.montecarlo",
        description=__doc__.splitlines()[0],
        epilog=f"Default scenario: {DEFAULT_SCENARIO}. Starts: [pi, 0, 0, 0] + N(0, STD^2) per coordinate.",
    )
    add_scenario_arguments(parser)
    parser.add_argument("--starts", type=int, default=100, help="perturbed starts per controller (default 100)")
    parser.add_argument("--seed", type=int, default=None, help="seed of the starts (default: 2026, starts.STARTS_SEED)")
    parser.add_argument("--std", type=float, default=None, help="perturbation std, rad and rad/s (default 0.05)")
    parser.add_argument("--verbose", action="store_true", help="one line per start")
    parser.add_argument("--csv", default=None, metavar="FILE", help="write one row per instance and start")
    parser.add_argument(
        "--png", default=None, metavar="FILE", help="draw the share handed off and balanced by each time"
    )
    return parser


def main(argv: list[str] | None = None) -> int:
    from acrobot_drake.swingup.starts import PERTURBATION_STD, STARTS_SEED, perturbed_starts

    prog = "python -m acrobot_drake.swingup.montecarlo"
    args = build_parser().parse_args(argv)
    try:
        if args.scenario is None:
            args.scenario = DEFAULT_SCENARIO
        if args.starts < 1:
            raise ScenarioError(f"--starts must be an integer >= 1, got {args.starts!r}")
        std = PERTURBATION_STD if args.std is None else args.std
        if not (np.isfinite(std) and std >= 0):
            raise ScenarioError(f"--std must be finite and >= 0, got {std!r}")
        for option, path in (("--csv", args.csv), ("--png", args.png)):
            if path is not None and Path(path).is_dir():
                raise ScenarioError(f"{option} {path!r} is a folder; name a file")
        scenario = scenario_from_args(args)
        check_budget(estimate(scenario), force=args.force, prog=prog)
    except ScenarioError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    seed = STARTS_SEED if args.seed is None else args.seed
    starts = perturbed_starts(args.starts, seed=seed, std=std)
    print(
        f"scenario {scenario.name!r}: {args.starts} starts [pi, 0, 0, 0] + N(0, {std:g}^2) (seed {seed}), "
        f"{scenario.duration:g} s, torque limit {scenario.torque_limit:g} N*m"
    )
    results = {}
    for name in scenario.controllers:
        wall, cpu = time.perf_counter(), time.process_time()
        outcomes = results[name] = run_starts(scenario, name, starts, progress=_stderr_progress(name))
        print(f"{name}:")
        if args.verbose:
            for i, o in enumerate(outcomes):
                entry = "never" if o.swing_up_s is None else f"{o.swing_up_s:6.2f}"
                print(f"  start {i:3d}: balanced={o.balanced!s:5} swing_up_s={entry} peak|u|={o.peak_abs_u:.3f}")
        print("  " + summary(outcomes).replace("\n", "\n  "))
        print(
            f"  {time.perf_counter() - wall:.1f} s wall, {time.process_time() - cpu:.1f} s CPU (shared machine: noisy)",
            flush=True,
        )
    if args.csv:
        write_csv(args.csv, results)
        print(f"wrote {args.csv}")
    if args.png:
        title = f"{scenario.name}: {args.starts} starts (seed {seed}), |u| <= {scenario.torque_limit:g} N*m"
        draw(args.png, results, title=title, duration=scenario.duration)
        print(f"wrote {args.png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_tool(main, prog="python -m acrobot_drake.swingup.montecarlo"))
