"""Compare discrete LQR and MPC balancing the acrobot: ``python -m acrobot_drake.compare``.

With no arguments it reproduces the paper's experiment (x0 = [0.02, 0, 0.001,
0.01], dt = 0.01 s, horizon 200, 5 s) for ``lqr``, ``mpc`` and ``mpc_paper``,
prints the metrics next to the paper's reported numbers and writes, into the
output folder: ``<controller>.csv`` logs, ``metrics.json``, ``scenario.yaml``
(the scenario actually run) and ``q1.png``, ``q1dot.png``, ``q2.png``,
``q2dot.png``, ``u.png``. With ``--meldis`` or ``--meshcat`` it then replays
every controller's acrobot side by side (:mod:`acrobot_drake.visualize`) and
writes ``replay.html``; ``--html`` and ``--animation`` write a replay page and
a GIF/MP4 anywhere.

``--scenario NAME`` runs a shipped scenario (``--list-scenarios`` lists them:
encoders with a Kalman filter, a torque limit, a push, model error, all of it);
when a Kalman filter runs, the CSVs gain the estimate's columns.

Exit status: 0 on success, 2 for bad input (one line on stderr naming the bad
value; nothing written), 1 if a run fails (nothing half-written). A run in which
the acrobot falls is a result (``success`` false in metrics.json), not a failure.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import shutil
import sys
import tempfile
from collections.abc import Callable
from pathlib import Path

import numpy as np

from acrobot_drake import visualize
from acrobot_drake.controllers import DESCRIPTIONS, DiscreteController, make_controller
from acrobot_drake.logs import write_csv
from acrobot_drake.lqr import Design, design_for
from acrobot_drake.metrics import SUCCESS_BAND_RAD, SUCCESS_WINDOW_S, compute_metrics
from acrobot_drake.paper import REPORTED
from acrobot_drake.paper_mpc import unconstrained_gain
from acrobot_drake.plots import FIGURE_FILES, write_figures
from acrobot_drake.scenario import (
    CONTROLLER_NAMES,
    Scenario,
    ScenarioError,
    dump_scenario,
    load_scenario,
    named_scenarios,
    validate,
)
from acrobot_drake.simulate import Trajectory, print_progress, simulate
from acrobot_drake.state import PUBLIC_STATE_NAMES, PUBLIC_STATE_UNITS

DEFAULT_OUT = Path("results") / "compare"


@dataclasses.dataclass
class Comparison:
    """The result of :func:`run_comparison`.

    Attributes:
        scenario: the scenario run. design: its linear model, weights and DLQR.
        trajectories: controller name -> logged run.
        metrics: controller name -> metrics (see :mod:`acrobot_drake.metrics`).
    """

    scenario: Scenario
    design: Design
    trajectories: dict[str, Trajectory]
    metrics: dict[str, dict]


def prepare(scenario: Scenario) -> tuple[Design, dict[str, DiscreteController]]:
    """Validates, designs and builds every controller before anything runs.

    Raises:
        ScenarioError: a bad value, or a design that cannot be made from it
            (no stabilising Riccati solution, a singular paper-MPC Hessian).
    """
    validate(scenario)
    try:
        design = design_for(scenario)
    except ValueError as e:
        raise ScenarioError(f"no LQR for Q = {scenario.Q!r}, R = {scenario.R!r}: {e}") from None
    controllers = {}
    for name in scenario.controllers:
        try:
            controllers[name] = make_controller(name, design=design, scenario=scenario)
        except ValueError as e:
            raise ScenarioError(str(e)) from None
    return design, controllers


def run_comparison(
    *, scenario: Scenario, progress: bool = False, meldis_lcm=None, realtime_rate: float = 0.0
) -> Comparison:
    """Runs every controller of the scenario on the nonlinear plant.

    Args:
        scenario: the scenario (validated here).
        progress: print progress lines to stderr.
        meldis_lcm: a DrakeLcm to publish the scene on for Meldis, or None.
        realtime_rate: target real-time rate for the simulations (0 = fastest).
    """
    design, controllers = prepare(scenario)
    trajectories, metrics = {}, {}
    for name, controller in controllers.items():
        if progress:
            print(f"running {name}: {DESCRIPTIONS[name]}", file=sys.stderr, flush=True)
        trajectory = simulate(
            scenario=scenario,
            controller=controller,
            meldis_lcm=meldis_lcm,
            realtime_rate=realtime_rate,
            progress=print_progress(name) if progress else None,
        )
        trajectories[name] = trajectory
        metrics[name] = compute_metrics(
            trajectory,
            Q=design.Q,
            R=float(design.R[0, 0]),
            dt=scenario.dt,
            solves=controller.solves_optimisation,
            torque_limit=float(scenario.torque_limit),
        )
    return Comparison(scenario=scenario, design=design, trajectories=trajectories, metrics=metrics)


def result_files(scenario: Scenario, *, plots: bool) -> list[str]:
    """The file names :func:`write_results` writes, in order."""
    names = [f"{name}.csv" for name in scenario.controllers] + ["metrics.json", "scenario.yaml"]
    return names + (list(FIGURE_FILES) if plots else [])


def write_results(
    comparison: Comparison,
    out_dir: Path,
    *,
    plots: bool = True,
    extras: dict[Path, Callable[[Path], object]] | None = None,
) -> list[Path]:
    """Writes the logs, metrics, scenario and figures into ``out_dir``.

    Everything is written into a staging folder first and moved into place only
    when complete, so a failure leaves no half-written results.

    Args:
        extras: more files, destination path -> a function writing that file's
            contents to the path it is given (the replay page, the animation).
            Each is written to a temporary file beside its destination first and
            moved into place with the rest, after everything was written.

    Returns:
        The paths written: those in ``out_dir``, then the extras.
    """
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    staging = Path(tempfile.mkdtemp(prefix=".compare-staging-", dir=out_dir))
    staged_extras: list[tuple[Path, Path]] = []
    try:
        for destination, write in (extras or {}).items():
            destination = Path(destination)
            destination.parent.mkdir(parents=True, exist_ok=True)
            handle, temporary = tempfile.mkstemp(
                prefix=f".{destination.stem}-", suffix=destination.suffix, dir=destination.parent
            )
            os.close(handle)
            staged_extras.append((Path(temporary), destination))
            write(Path(temporary))
            os.chmod(temporary, 0o666 & ~_umask())  # mkstemp's 0600 -> an ordinary file's mode
        for name, tr in comparison.trajectories.items():
            write_csv(staging / f"{name}.csv", t=tr.t, x=tr.x, u=tr.u, x_hat=tr.x_hat)
        (staging / "metrics.json").write_text(json.dumps(comparison.metrics, indent=2, allow_nan=False) + "\n")
        (staging / "scenario.yaml").write_text(dump_scenario(comparison.scenario))
        if plots:
            write_figures(comparison.trajectories, staging, subtitle=_subtitle(comparison))
        names = result_files(comparison.scenario, plots=plots)
        written = sorted(p.name for p in staging.iterdir())
        if written != sorted(names):
            raise RuntimeError(f"internal error: wrote {written}, expected {sorted(names)}")
        paths = []
        for name in names:
            os.replace(staging / name, out_dir / name)
            paths.append(out_dir / name)
        for temporary, destination in staged_extras:
            os.replace(temporary, destination)
            paths.append(destination)
        return paths
    finally:
        shutil.rmtree(staging, ignore_errors=True)
        for temporary, _ in staged_extras:
            temporary.unlink(missing_ok=True)


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _subtitle(comparison: Comparison) -> str:
    sc = comparison.scenario
    limit = "none" if math.isinf(sc.torque_limit) else f"{sc.torque_limit:g} N·m"
    q = ", ".join(f"{v:g}" for v in np.diag(comparison.design.Q))
    x0 = ", ".join(f"{v:g}" for v in sc.x0)
    text = (
        f"scenario {sc.name}: x0 = [{x0}], dt = {sc.dt:g} s, Spong parameters (paper's Table 1 unavailable)\n"
        f"Q = diag({q}), R = {sc.R:g}, horizon {sc.mpc.horizon}, mpc_paper W = {sc.mpc_paper.W:g}, "
        f"torque limit {limit}"
    )
    if sc.description != Scenario().description:
        text += f"\n{sc.description}"
    return text


def _balanced_text(metrics: dict) -> str:
    if metrics["success"]:
        return "yes"
    stopped = metrics.get("stopped_at_s")
    return "NO" if stopped is None else f"NO, stopped {stopped:.2f} s"


def _fmt(value) -> str:
    if value is None:
        return "not settled"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value)


def format_report(comparison: Comparison) -> str:
    """The comparison table, next to the paper's reported numbers, as text."""
    sc, design = comparison.scenario, comparison.design
    names = list(comparison.metrics)
    lines = []
    limit = "none" if math.isinf(sc.torque_limit) else f"{sc.torque_limit:g} N*m"
    lines.append(f"Scenario {sc.name!r}: x0 = {list(sc.x0)}, dt = {sc.dt:g} s, {sc.duration:g} s simulated")
    lines.append(f"  {sc.description}")
    lines.append(
        "Plant: Spong acrobot parameters from models/acrobot.urdf (the paper's Table 1 is "
        "unavailable), frictionless, continuous-time, elbow torque held over each period."
    )
    lines.append(
        f"Weights: Q = diag{tuple(float(v) for v in np.diag(design.Q))} (public order q1, q1dot, q2, q2dot), "
        f"R = {sc.R:g}; torque limit {limit}."
    )
    lines.append(
        f"  lqr: u = -K x, K = {np.array2string(design.K[0], precision=2, separator=', ')}, "
        f"closed-loop spectral radius {design.spectral_radius(design.K):.4f}."
    )
    lines.append(
        f"  mpc: horizon {sc.mpc.horizon}, terminal cost {sc.mpc.terminal_cost}, formulation {sc.mpc.formulation}"
        + (f" (solver {sc.mpc.solver})" if sc.mpc.formulation != "active_set" else "")
        + ", |u| <= torque limit as a constraint."
    )
    if "mpc_paper" in names:
        cfg = sc.mpc_paper
        rho = design.spectral_radius(unconstrained_gain(design, horizon=cfg.horizon, W=cfg.W))
        line = f"  mpc_paper: horizon {cfg.horizon}, C = I, no terminal cost, W = {cfg.W:g}: spectral radius {rho:.4f}."
        if cfg.W != sc.R:
            try:
                rho_same = design.spectral_radius(unconstrained_gain(design, horizon=cfg.horizon, W=float(sc.R)))
                line += f" With W = R = {sc.R:g} (the paper's 'same parameters') it would be {rho_same:.4f}"
                line += " (unstable)." if rho_same >= 1.0 else "."
            except ValueError:
                pass
        lines.append(line)
    lines.append("")
    header = ["quantity", "paper MPC", "paper LQR", *names]
    rows = [header]
    for q in REPORTED:
        row = [f"{q.label} ({q.unit})", _fmt(q.mpc), _fmt(q.lqr)]
        row += [_fmt(comparison.metrics[n][q.metric][q.state]) for n in names]
        rows.append(row)
    rows.append(["max |u| (N*m)", "-", "-", *[_fmt(comparison.metrics[n]["max_abs_u"]) for n in names]])
    rows.append(["cost sum x'Qx + R u^2", "-", "-", *[_fmt(comparison.metrics[n]["cost"]) for n in names]])
    rows.append(["||x(T)||", "-", "-", *[_fmt(comparison.metrics[n]["final_state_norm"]) for n in names]])
    rows.append(["fallbacks to sat. LQR", "-", "-", *[str(comparison.metrics[n]["fallbacks"]) for n in names]])
    rows.append(
        [
            "steps at torque limit (%)",
            "-",
            "-",
            *[f"{100 * comparison.metrics[n]['torque_limit_fraction']:.1f}" for n in names],
        ]
    )
    rows.append(
        [
            f"balanced (|q| <= {SUCCESS_BAND_RAD:g} rad, last {SUCCESS_WINDOW_S:g} s)",
            "-",
            "-",
            *[_balanced_text(comparison.metrics[n]) for n in names],
        ]
    )
    if any("estimation_rms" in comparison.metrics[n] for n in names):
        for state, unit in zip(PUBLIC_STATE_NAMES, PUBLIC_STATE_UNITS, strict=True):
            rows.append(
                [
                    f"RMS {state} - estimate ({unit})",
                    "-",
                    "-",
                    *[_fmt(comparison.metrics[n].get("estimation_rms", {}).get(state, "-")) for n in names],
                ]
            )
    for stat in ("median", "p99"):
        rows.append(
            [
                f"solve time {stat} (ms)",
                "-",
                "-",
                *[
                    _fmt(comparison.metrics[n]["solve_time_ms"][stat])
                    if "solve_time_ms" in comparison.metrics[n]
                    else "-"
                    for n in names
                ],
            ]
        )
    widths = [max(len(r[i]) for r in rows) for i in range(len(header))]
    for j, r in enumerate(rows):
        lines.append("  ".join(cell.ljust(widths[i]) if i == 0 else cell.rjust(widths[i]) for i, cell in enumerate(r)))
        if j == 0:
            lines.append("  ".join("-" * w for w in widths))
    lines.append("")
    lines.append(
        "Settling = time after which the signal stays within 2% of its peak |value|; the paper's "
        "numbers come from other (unknown) parameters and weights: compare orderings, not values."
    )
    return "\n".join(lines)


class _OneLineParser(argparse.ArgumentParser):
    """argparse, but a usage error is one line on stderr and exit status 2."""

    def error(self, message: str):
        self.exit(2, f"{self.prog}: error: {message} (see --help)\n")


def _controller_list(text: str) -> list[str]:
    names = [n.strip() for n in text.split(",") if n.strip()]
    if not names:
        raise argparse.ArgumentTypeError(f"no controller named in {text!r}")
    for n in names:
        if n not in CONTROLLER_NAMES:
            raise argparse.ArgumentTypeError(f"unknown controller {n!r}; choose from {', '.join(CONTROLLER_NAMES)}")
    return names


def build_parser() -> argparse.ArgumentParser:
    controllers_help = "; ".join(f"{n}: {DESCRIPTIONS[n]}" for n in CONTROLLER_NAMES)
    parser = _OneLineParser(
        prog="python -m acrobot_drake.compare",
        description=(
            "Balance the Spong acrobot at the upright with discrete LQR and MPC in a Drake diagram, "
            "and compare them with the paper's reported results. With no options it reproduces the "
            "paper's experiment. States are [q1, q1dot, q2, q2dot] in rad and rad/s, q = 0 upright; "
            "torque in N*m."
        ),
        epilog=(
            "Writes into --out: <controller>.csv (t,q1,q1dot,q2,q2dot,u, plus q1_hat..q2dot_hat when a Kalman "
            "filter runs), metrics.json (incl. success, torque_limit_fraction, estimation_rms), scenario.yaml "
            "(the scenario actually run), q1.png, q1dot.png, q2.png, q2dot.png, u.png, and with --meldis or "
            "--meshcat replay.html. "
            "Exit status 2 for bad input (nothing written), 1 if a run fails."
        ),
    )
    parser.add_argument(
        "--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})"
    )
    parser.add_argument(
        "--scenario",
        metavar="NAME_OR_FILE",
        help="a shipped scenario name (see --list-scenarios) or a scenario YAML file; options below override it",
    )
    parser.add_argument(
        "--list-scenarios", action="store_true", help="print the shipped scenarios, one line each, and exit"
    )
    parser.add_argument(
        "--x0",
        type=float,
        nargs=4,
        metavar=("Q1", "Q1DOT", "Q2", "Q2DOT"),
        help="initial state, rad and rad/s (default 0.02 0 0.001 0.01)",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="simulated time, s (default 5)")
    parser.add_argument(
        "--dt", type=float, metavar="S", help="control period and discretisation step, s (default 0.01)"
    )
    parser.add_argument(
        "--horizon", type=int, metavar="N", help="MPC horizon in steps, for mpc and mpc_paper (default 200)"
    )
    parser.add_argument(
        "--torque-limit", type=float, metavar="NM", help="|u| limit in N*m, 'inf' for none (default none)"
    )
    parser.add_argument(
        "--controllers",
        type=_controller_list,
        metavar="LIST",
        help=f"comma-separated, default lqr,mpc,mpc_paper. {controllers_help}",
    )
    parser.add_argument("--no-plots", action="store_true", help="skip the PNG figures")
    parser.add_argument(
        "--meldis",
        action="store_true",
        help="after the runs, replay every controller's acrobot side by side (own colour, name plate) in "
        "real time over LCM, for a running `python -m pydrake.visualization.meldis`; works the same with "
        "no Meldis listening. Also writes the replay page (--html)",
    )
    parser.add_argument(
        "--meshcat",
        action="store_true",
        help="the same side-by-side replay in Drake's own Meshcat server (its URL is printed; on a terminal "
        "it waits for Enter before playing and before quitting). Also writes the replay page (--html)",
    )
    parser.add_argument(
        "--html",
        type=Path,
        metavar="FILE",
        help="write a self-contained replay page (Meshcat recording, plays offline in a browser) to FILE; "
        "default <out>/replay.html when --meldis or --meshcat is given",
    )
    parser.add_argument(
        "--animation",
        type=Path,
        metavar="FILE",
        help="write a side-view animation of every controller's acrobot with a time readout: FILE.gif, "
        "or FILE.mp4 when ffmpeg is on PATH",
    )
    parser.add_argument(
        "--animation-fps",
        type=float,
        default=20.0,
        metavar="FPS",
        help="frames per simulated second of --animation; it plays in real time (default 20)",
    )
    return parser


def scenario_from_args(args: argparse.Namespace) -> Scenario:
    """The scenario file (or defaults) with the command line's overrides applied."""
    scenario = load_scenario(args.scenario)
    overrides = {}
    if args.x0 is not None:
        overrides["x0"] = list(args.x0)
    if args.duration is not None:
        overrides["duration"] = args.duration
    if args.dt is not None:
        overrides["dt"] = args.dt
    if args.torque_limit is not None:
        overrides["torque_limit"] = args.torque_limit
    if args.controllers is not None:
        overrides["controllers"] = args.controllers
    if args.horizon is not None:
        overrides["mpc"] = dataclasses.replace(scenario.mpc, horizon=args.horizon)
        overrides["mpc_paper"] = dataclasses.replace(scenario.mpc_paper, horizon=args.horizon)
    changed = [f for f in ("x0", "duration", "dt", "torque_limit", "horizon") if getattr(args, f) is not None]
    if changed:
        # Say in the name itself that this is not the file's scenario as shipped.
        shown = ", ".join(f"{f}={_override_text(getattr(args, f))}" for f in changed)
        overrides["name"] = f"{scenario.name} ({shown})"
    return validate(dataclasses.replace(scenario, **overrides))


def format_scenario_list() -> str:
    """The shipped scenarios, ``name  description``, one per line, sorted by name."""
    rows = []
    for name, path in sorted(named_scenarios().items()):
        try:
            description = load_scenario(path).description
        except ScenarioError as e:
            description = f"(unreadable: {e})"
        rows.append((name, description))
    width = max(len(name) for name, _ in rows)
    return "\n".join(f"{name.ljust(width)}  {description}" for name, description in rows)


def _override_text(value) -> str:
    if isinstance(value, (list, tuple)):
        return "[" + ", ".join(f"{v:g}" for v in value) + "]"
    return f"{value:g}"


def _watch(comparison: Comparison, *, meldis_lcm, meshcat) -> None:
    """The live replays after the results are written: Meldis, then Meshcat."""
    dt = comparison.scenario.dt
    if meldis_lcm is not None:
        print(
            f"replaying in real time to Meldis on {meldis_lcm.get_lcm_url()} (start it first: python -m "
            f"pydrake.visualization.meldis -p 7000 --meshcat-params {visualize.meldis_camera_file()})",
            file=sys.stderr,
            flush=True,
        )
        visualize.show_in_meldis(comparison.trajectories, lcm=meldis_lcm, dt=dt)
    if meshcat is not None:
        interactive = sys.stdin is not None and sys.stdin.isatty()
        if interactive:
            input(f"Open {meshcat.web_url()}, then press Enter to play the replay... ")
        print(f"replaying in real time in Meshcat at {meshcat.web_url()}", file=sys.stderr, flush=True)
        visualize.show_in_meshcat(comparison.trajectories, meshcat=meshcat, dt=dt)
        if interactive:
            input("Done: Meshcat's Animations controls replay it. Press Enter to quit (the page stops with this). ")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    if args.list_scenarios:
        print(format_scenario_list())
        return 0
    try:
        scenario = scenario_from_args(args)
    except ScenarioError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    if args.animation is not None:
        try:
            visualize.check_animation_target(args.animation)
            if not (math.isfinite(args.animation_fps) and args.animation_fps > 0):
                raise ValueError(f"--animation-fps must be > 0, got {args.animation_fps!r}")
        except ValueError as e:
            print(f"{prog}: error: {e}", file=sys.stderr)
            return 2
    meldis_lcm = meshcat = None
    if args.meldis:
        from pydrake.lcm import DrakeLcm

        try:
            meldis_lcm = DrakeLcm()
        except Exception as e:  # no multicast route, for one
            print(f"{prog}: error: cannot open LCM for --meldis: {e}", file=sys.stderr)
            return 2
    if args.meshcat:
        from pydrake.geometry import Meshcat

        try:
            meshcat = Meshcat()
        except Exception as e:  # no free port, for one
            print(f"{prog}: error: cannot start Meshcat for --meshcat: {e}", file=sys.stderr)
            return 2
        print(f"Meshcat: open {meshcat.web_url()} in a browser", file=sys.stderr, flush=True)
    html = args.html
    if html is None and (args.meldis or args.meshcat):
        html = Path(args.out) / visualize.REPLAY_HTML
    try:
        # prepare() inside raises ScenarioError before anything runs or is written.
        comparison = run_comparison(scenario=scenario, progress=True)
    except ScenarioError as e:
        print(f"{prog}: error: {e}", file=sys.stderr)
        return 2
    except Exception as e:
        print(f"{prog}: error: the run failed, nothing was written: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    extras = {}
    if html is not None:
        extras[html] = lambda path: path.write_text(visualize.replay_html(comparison.trajectories, dt=scenario.dt))
    if args.animation is not None:
        extras[args.animation] = lambda path: visualize.write_animation(
            comparison.trajectories, path, fps=args.animation_fps, dt=scenario.dt
        )
    try:
        paths = write_results(comparison, args.out, plots=not args.no_plots, extras=extras)
    except Exception as e:
        print(f"{prog}: error: cannot write results to {str(args.out)!r}: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(format_report(comparison))
    in_out = [p.name for p in paths if p.parent == Path(args.out)]
    print(f"\nWrote {len(in_out)} files to {args.out}/: {', '.join(in_out)}")
    for path in paths:
        if path.parent != Path(args.out):
            print(f"Wrote {path}")
    if meldis_lcm is not None or meshcat is not None:
        print("\nSide by side, along +y (the joint axis):\n" + visualize.legend_text(comparison.trajectories))
        sys.stdout.flush()
    try:
        _watch(comparison, meldis_lcm=meldis_lcm, meshcat=meshcat)
    except KeyboardInterrupt:
        print(f"{prog}: replay stopped; the results are written", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
