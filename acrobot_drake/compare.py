"""Compare discrete LQR and MPC balancing the acrobot: ``python -m acrobot_drake.compare``.

With no arguments it reproduces the paper's experiment (x0 = [0.02, 0, 0.001,
0.01], dt = 0.01 s, horizon 200, 5 s) for ``lqr``, ``mpc`` and ``mpc_paper``,
prints the metrics next to the paper's reported numbers and writes, into the
output folder: ``<controller>.csv`` logs, ``metrics.json``, ``scenario.yaml``
(the scenario actually run) and ``q1.png``, ``q1dot.png``, ``q2.png``,
``q2dot.png``, ``u.png``. With ``--meldis`` or ``--meshcat`` it then replays
every controller's acrobot side by side (:mod:`acrobot_drake.viz`) and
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
import math
import sys
from pathlib import Path

from acrobot_drake import viz
from acrobot_drake.budget import check_budget, estimate
from acrobot_drake.checks import ScenarioError
from acrobot_drake.cli import (
    OneLineParser,
    add_scenario_arguments,
    format_scenario_list,
    output_folder,
    run_tool,
    scenario_from_args,
)
from acrobot_drake.comparison import Comparison, run_comparison
from acrobot_drake.results.report import format_report
from acrobot_drake.results.writer import COMPARE_SIGNATURE, check_output_folder, write_results

__all__ = ["Comparison", "build_parser", "main", "run_comparison", "write_results"]

DEFAULT_OUT = Path("results") / "compare"


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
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
        "--out",
        type=output_folder,
        default=DEFAULT_OUT,
        metavar="DIR",
        help=f"output folder (default {DEFAULT_OUT}), replaced as a whole by each complete run; it must be new, "
        "empty or an earlier result",
    )
    parser.add_argument(
        "--list-scenarios", action="store_true", help="print the shipped scenarios, one line each, and exit"
    )
    add_scenario_arguments(parser)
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
    parser.add_argument(
        "--animation-layout",
        default="row",
        metavar="LAYOUT",
        help="--animation's layout: row (the robots side by side, default) or panel (the robots above, q1, q2 "
        "and u against time below with a cursor)",
    )
    parser.add_argument(
        "--animation-size",
        default="1280x720",
        metavar="WxH",
        help="--animation's size in pixels, even numbers, at least 320x180 (default 1280x720, a 16:9 slide)",
    )
    return parser


def _animation_size(text: str) -> tuple[int, int]:
    """``WxH`` -> (W, H) pixels; ScenarioError (one line) unless both are even integers >= 320 x 180."""
    parts = text.lower().split("x")
    try:
        width, height = (int(v) for v in parts)
    except ValueError:
        raise ScenarioError(f"--animation-size must be WxH in pixels (e.g. 1280x720), got {text!r}") from None
    if width < 320 or height < 180 or width % 2 or height % 2:
        raise ScenarioError(f"--animation-size must be even and at least 320x180 pixels, got {text!r}")
    return width, height


def _watch(comparison: Comparison, *, meldis_lcm, meshcat) -> None:
    """The live replays after the results are written: Meldis, then Meshcat."""
    dt = comparison.scenario.dt
    if meldis_lcm is not None:
        print(
            f"replaying in real time to Meldis on {meldis_lcm.get_lcm_url()} (start it first: python -m "
            f"pydrake.visualization.meldis -p 7000 --meshcat-params {viz.meldis_camera_file()})",
            file=sys.stderr,
            flush=True,
        )
        viz.show_in_meldis(comparison.trajectories, lcm=meldis_lcm, dt=dt)
    if meshcat is not None:
        interactive = sys.stdin is not None and sys.stdin.isatty()
        if interactive:
            input(f"Open {meshcat.web_url()}, then press Enter to play the replay... ")
        print(f"replaying in real time in Meshcat at {meshcat.web_url()}", file=sys.stderr, flush=True)
        viz.show_in_meshcat(comparison.trajectories, meshcat=meshcat, dt=dt)
        if interactive:
            input("Done: Meshcat's Animations controls replay it. Press Enter to quit (the page stops with this). ")


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    prog = parser.prog
    if args.list_scenarios:
        print(format_scenario_list())
        return 0
    html = args.html
    if html is None and (args.meldis or args.meshcat):
        html = Path(args.out) / viz.REPLAY_HTML
    try:
        # Everything a bad request can be refused for, before anything is built.
        scenario = scenario_from_args(args)
        frames = None
        if args.animation is not None:
            viz.check_animation_target(args.animation)
            if not (math.isfinite(args.animation_fps) and args.animation_fps > 0):
                raise ScenarioError(f"--animation-fps must be finite and > 0, got {args.animation_fps!r}")
            if args.animation_layout not in viz.ANIMATION_LAYOUTS:
                raise ScenarioError(
                    f"--animation-layout must be one of {', '.join(viz.ANIMATION_LAYOUTS)}, "
                    f"got {args.animation_layout!r}"
                )
            animation_size = _animation_size(args.animation_size)
            frames = viz.animation_frame_count(scenario.num_steps * scenario.dt, args.animation_fps)
        check_budget(estimate(scenario, frames=frames), force=args.force, prog=prog)
        check_output_folder(args.out, signature=COMPARE_SIGNATURE)
        for option, path in (("--html", html), ("--animation", args.animation)):
            if path is not None and Path(path).is_dir():
                raise ScenarioError(f"{option} {str(path)!r} is a folder; name a file")
    except (ScenarioError, ValueError) as e:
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
        extras[html] = lambda path: path.write_text(
            viz.replay_html(comparison.trajectories, dt=scenario.dt, torque_limit=scenario.torque_limit)
        )
    if args.animation is not None:
        extras[args.animation] = lambda path: viz.write_animation(
            comparison.trajectories,
            path,
            fps=args.animation_fps,
            dt=scenario.dt,
            size=animation_size,
            layout=args.animation_layout,
            torque_limit=scenario.torque_limit,
        )
    try:
        paths = write_results(comparison, args.out, plots=not args.no_plots, extras=extras)
    except ScenarioError as e:
        print(f"{prog}: error: {e}; nothing was changed", file=sys.stderr)
        return 2
    except Exception as e:
        print(
            f"{prog}: error: cannot write results to {str(args.out)!r} (nothing was changed): {type(e).__name__}: {e}",
            file=sys.stderr,
        )
        return 1
    print(format_report(comparison))
    in_out = [p.name for p in paths if p.parent == Path(args.out)]
    print(f"\nWrote {len(in_out)} files to {args.out}/: {', '.join(in_out)}")
    for path in paths:
        if path.parent != Path(args.out):
            print(f"Wrote {path}")
    if meldis_lcm is not None or meshcat is not None:
        print("\nSide by side, along +y (the joint axis):\n" + viz.legend_text(comparison.trajectories))
        sys.stdout.flush()
    try:
        _watch(comparison, meldis_lcm=meldis_lcm, meshcat=meshcat)
    except KeyboardInterrupt:
        print(f"{prog}: replay stopped; the results are written", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(run_tool(main, prog="python -m acrobot_drake.compare"))
