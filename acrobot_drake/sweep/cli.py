"""``python -m acrobot_drake.sweep``: regions of attraction and robustness sweeps.

Exit status: 0 when the sweep is complete and its summary and figures are
written; 2 for a bad spec or option (one line on stderr naming the value,
nothing written); 1 if a run fails (the chunks finished so far are kept:
``--resume`` continues); 3 if stopped early by ``--stop-after-chunks``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path

import numpy as np

from acrobot_drake.sweep.engine import atomic_write_text, run_sweep
from acrobot_drake.sweep.figures import write_figures
from acrobot_drake.sweep.spec import ROBUSTNESS_FIELDS, STATE_AXES, GridSlice, SpecError, load_spec
from acrobot_drake.sweep.summary import summarise, summary_json, summary_markdown, timing

DEFAULT_OUT = Path("results") / "sweep"

EPILOG = f"""
With no options it runs the default spec: clipped LQR and the MPC at 3 N*m from
a grid on the (q1, q2) slice at zero speed, sheared along the thin band
q2 ~ -2.3 q1 where the acrobot can be balanced (docs/sweeps.md), 5 s runs.

A spec file (YAML, typed: unknown keys are errors) has: name, description,
base (a shipped scenario name or a scenario file), duration, controllers,
torque_limits, and the axes grids, rays, samples, robustness; see
acrobot_drake/sweep/spec.py and acrobot_drake/sweep/examples/. Robustness
fields: {", ".join(ROBUSTNESS_FIELDS)}.

Writes into --out: runs.parquet (one row per run: inputs, outcome balanced /
fell / ran away, stop time and reason, cost, max |u|, fallbacks, solve times),
sweep.yaml (the spec actually run), summary.json, summary.md and PNG figures,
and chunks/ (the per-chunk Parquet files --resume continues from).

The work is estimated and printed before it starts; progress goes to stderr.
A --scheduler's workers must import this package (same Python environment,
PYTHONPATH if it is not installed).
"""


def _grid_option(text: str) -> tuple[str, float, float, int]:
    try:
        axis, rest = text.split("=", 1)
        lo, hi, num = rest.split(":")
        lo_f, hi_f, num_i = float(lo), float(hi), int(num)
    except ValueError:
        raise SpecError(f"--grid {text!r} must be AXIS=MIN:MAX:N, e.g. q1=-0.2:0.2:21") from None
    if axis not in STATE_AXES:
        raise SpecError(f"--grid {text!r}: axis must be one of {', '.join(STATE_AXES)}")
    if not (math.isfinite(lo_f) and math.isfinite(hi_f) and hi_f > lo_f) or num_i < 2:
        raise SpecError(f"--grid {text!r}: needs finite MIN < MAX and N >= 2")
    return axis, lo_f, hi_f, num_i


def _list_option(text: str, what: str, convert) -> list:
    try:
        values = [convert(v.strip()) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SpecError(f"--{what} {text!r} must be a comma-separated list") from None
    if not values:
        raise SpecError(f"--{what} {text!r} is empty")
    return values


def _float(text: str) -> float:
    return math.inf if text.lower() in ("inf", ".inf", "none") else float(text)


def build_spec(args):
    """The spec the options ask for (the file's, then the overrides)."""
    spec = load_spec(args.spec)
    if args.controllers is not None:
        spec.controllers = _list_option(args.controllers, "controllers", str)
    if args.torque_limits is not None:
        spec.torque_limits = _list_option(args.torque_limits, "torque-limits", _float)
    if args.duration is not None:
        spec.duration = args.duration
    if args.grid:
        grids = [_grid_option(text) for text in args.grid]
        if len(grids) > 2:
            raise SpecError("--grid is given at most twice (the two axes of one slice)")
        if len(grids) == 2:
            (a, lo_a, hi_a, n_a), (b, lo_b, hi_b, n_b) = grids
            if a == b:
                raise SpecError(f"--grid names {a!r} twice")
            spec.grids = [GridSlice(axes=[a, b], min=[lo_a, lo_b], max=[hi_a, hi_b], num=[n_a, n_b])]
        else:
            axis, lo, hi, num = grids[0]
            if not spec.grids or axis not in spec.grids[0].axes:
                on = f"on ({', '.join(spec.grids[0].axes)})" if spec.grids else "absent"
                raise SpecError(f"--grid {axis}: the spec's first grid is {on}; give --grid twice for a new slice")
            k = spec.grids[0].axes.index(axis)
            spec.grids[0].min[k], spec.grids[0].max[k], spec.grids[0].num[k] = lo, hi, num
    return spec


def _certificate(path: str | None):
    if path is None:
        return None
    try:
        data = json.loads(Path(path).read_text())
        P, rho = np.asarray(data["P"], dtype=float), float(data["rho"])
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SpecError(f"--certificate {path!r}: needs JSON with P (4x4, public order) and rho: {e}") from None
    if P.shape != (4, 4) or not np.all(np.isfinite(P)) or not rho > 0:
        raise SpecError(f"--certificate {path!r}: P must be a finite 4x4 matrix and rho > 0")
    return P, rho


def _oracle(path: str | None):
    if path is None:
        return None
    from acrobot_drake.nmpc.oracle import oracle_columns

    try:
        return oracle_columns(path)
    except (OSError, ValueError, KeyError, TypeError) as e:
        raise SpecError(f"--oracle {path!r}: not an oracle CSV file ({type(e).__name__}: {e})") from None


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="python -m acrobot_drake.sweep",
        description="Regions of attraction and Monte Carlo robustness sweeps of the acrobot's controllers, "
        "each run through the same closed-loop diagram that compare runs, on Dask distributed.",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--spec", metavar="FILE", help="the sweep spec (YAML); default: the built-in default spec")
    parser.add_argument("--controllers", metavar="LIST", help="comma-separated controllers, e.g. lqr,mpc")
    parser.add_argument("--torque-limits", metavar="LIST", help="comma-separated motor limits in N*m (inf: none)")
    parser.add_argument(
        "--grid",
        metavar="AXIS=MIN:MAX:N",
        action="append",
        help="twice: replace the grids by one plain grid on these two axes (q1, q1dot, q2, q2dot; rad, rad/s); "
        "once: change that axis of the spec's first grid",
    )
    parser.add_argument("--duration", type=float, metavar="S", help="simulated time of every run, s")
    parser.add_argument(
        "--workers", type=int, metavar="N", help="local Dask worker processes (default: cores; 0: no Dask)"
    )
    parser.add_argument("--scheduler", metavar="ADDR", help="run on an existing Dask cluster, tcp://HOST:PORT")
    parser.add_argument("--chunk-runs", type=int, metavar="N", help="runs per Dask task (default: automatic)")
    parser.add_argument(
        "--resume", action="store_true", help="continue the sweep in --out, computing only missing chunks"
    )
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, metavar="DIR", help=f"output folder ({DEFAULT_OUT})")
    parser.add_argument(
        "--certificate", metavar="FILE", help="JSON {P: 4x4 public order, rho}: draw x^T P x <= rho on every slice"
    )
    parser.add_argument(
        "--oracle",
        metavar="FILE",
        help="a python -m acrobot_drake.nmpc.oracle CSV: draw its verdicts over the ROA and radius figures",
    )
    parser.add_argument("--dry-run", action="store_true", help="print the estimate of the work and exit")
    parser.add_argument("--stop-after-chunks", type=int, metavar="K", help=argparse.SUPPRESS)
    return parser.parse_args(argv)


def _lqr_certificate(spec, summary: dict):
    """((P, rho), facts) of the clipped LQR's SOS certificate at the spec's first
    limit: drawn on every slice, its volume set against the sampled ROA volume of
    lqr at that limit where the spec samples 4-D states."""
    from acrobot_drake.roa import certify
    from acrobot_drake.scenario import load_scenario, validate

    limit = float(spec.torque_limits[0])
    scenario = validate(dataclasses.replace(load_scenario(spec.base), torque_limit=limit, controllers=["lqr"]))
    cert = certify(scenario, candidate="dare")
    facts = {"torque_limit": limit, "rho": cert.rho, "rho_sos": cert.rho_sos, "volume": cert.volume}
    for row in summary.get("samples", []):
        if row["controller"] == "lqr" and float(row["torque_limit"]) == limit and row["volume"] > 0:
            facts["sampled_lqr_volume"] = row["volume"]
            facts["share_of_sampled_volume"] = cert.volume / row["volume"]
            break
    return (np.asarray(cert.P, dtype=float), cert.rho), facts


def main(argv=None) -> int:
    args = parse_args(argv)
    try:
        spec = build_spec(args)
        certificate = _certificate(args.certificate)
        oracle = _oracle(args.oracle)
        if args.dry_run:
            from acrobot_drake.sweep.engine import describe, estimate_range
            from acrobot_drake.sweep.spec import count_runs, validate_spec, work_items

            validate_spec(spec)
            items = work_items(spec)
            workers = args.workers if args.workers is not None else None
            print(f"sweep {spec.name!r}: {describe(spec, items)}")
            low, high = estimate_range(items, spec.duration, workers)
            print(f"  {count_runs(items)} runs; estimated {low} to {high}")
            return 0
        result = run_sweep(
            spec,
            args.out,
            workers=args.workers,
            scheduler=args.scheduler,
            chunk_runs=args.chunk_runs,
            resume=args.resume,
            max_chunks=args.stop_after_chunks,
        )
    except SpecError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    if not result.complete:
        print(f"stopped with {result.runs_done_now} runs done; continue with --resume", file=sys.stderr)
        return 3
    summary = summarise(result.table, spec)
    if certificate is None and "lqr" in spec.controllers and spec.torque_limits:
        certificate, summary["certificate"] = _lqr_certificate(spec, summary)
    fresh = result.runs_done_now == result.runs_total
    summary["timing"] = timing(
        result.table, wall_s=result.wall_s if fresh else None, workers=result.workers if fresh else None
    )
    atomic_write_text(args.out / "summary.json", summary_json(summary))
    markdown = summary_markdown(summary)
    if "certificate" in summary:
        c = summary["certificate"]
        markdown += (
            f"\n\n## The certified set\n\nClipped LQR at {c['torque_limit']:g} N·m: x^T S x <= {c['rho']:.4g} "
            f"(SOS level {c['rho_sos']:.4g}; S the DARE solution), 4-volume {c['volume']:.3g} rad²(rad/s)², drawn "
            "on every slice."
        )
        if "share_of_sampled_volume" in c:
            markdown += (
                f" It is {100 * c['share_of_sampled_volume']:.1f}% of lqr's sampled ROA volume "
                f"({c['sampled_lqr_volume']:.3g}, within the sampled box)."
            )
        markdown += "\n"
    atomic_write_text(args.out / "summary.md", markdown)
    figures = write_figures(result.table, spec, args.out, certificate=certificate, oracle=oracle)
    print(markdown)
    overhead = summary["timing"].get("engine_overhead")
    busy = summary["timing"].get("sum_of_run_wall_s_per_worker")
    engine = "" if overhead is None else f" (the runs' own wall time / workers: {busy:.1f} s, overhead {overhead:+.0%})"
    print(
        f"{result.runs_total} runs ({result.runs_done_now} computed now) in {result.wall_s:.1f} s on "
        f"{result.workers or 'no'} workers{engine}; wrote {args.out}/runs.parquet, summary.json, summary.md and "
        f"{len(figures)} figures",
        file=sys.stderr,
    )
    return 0
