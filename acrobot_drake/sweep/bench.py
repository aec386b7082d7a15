"""``python -m acrobot_drake.sweep.bench``: how fast one closed-loop run is, and where its time goes.

Runs a sample of the default spec's work (every ``--stride``-th grid cell, each
controller) in this process through :func:`acrobot_drake.sweep.adapter.run_one`,
and prints per controller and outcome the median wall and CPU time of a run and
the runs per second per core (1 / median CPU time). With ``--profile`` it
profiles one run per (controller, outcome) with cProfile and splits its time
into: building the diagram, the Simulator's own C++ time (integrator steps,
plant dynamics, loggers, event dispatch: it cannot be split from Python), and
the Python callbacks the integration calls (the simulator's monitor, the
controller's update, the public-state converter).

Times are measured on a shared machine: they move from run to run.
"""

from __future__ import annotations

import argparse
import cProfile
import dataclasses
import pstats
import time

import numpy as np

from acrobot_drake.sweep.adapter import run_one
from acrobot_drake.sweep.engine import item_scenario, proven_sets
from acrobot_drake.sweep.spec import SweepSpec, validate_spec, work_items

#: (file suffix, function name) -> what it is, for the profile's split.
CALLBACKS: dict[tuple[str, str], str] = {
    ("simulate.py", "monitor"): "simulator monitor (Python, every integrator step)",
    ("controllers.py", "_update"): "controller update (Python, every dt)",
    ("state.py", "_calc_public"): "public-state converter (Python, per evaluation)",
}
PHASES: dict[tuple[str, str], str] = {
    ("simulate.py", "add_closed_loop"): "building the diagram",
    ("simulate.py", "read_trajectory"): "reading the loggers",
}


def _find(stats: pstats.Stats, suffix: str, name: str) -> tuple[int, float, float]:
    """(calls, own time, cumulative time) of a function in the profile, s."""
    calls, own, cumulative = 0, 0.0, 0.0
    for (file, _, func), (_, nc, tt, ct, _) in stats.stats.items():
        # Python functions by (file, name); C++ bindings as "<built-in method pydrake....name>".
        if (file.endswith(suffix) and func == name) or (file == "~" and func.endswith(f".{name}>")):
            calls, own, cumulative = calls + nc, own + tt, cumulative + ct
    return calls, own, cumulative


def profile_run(scenario) -> dict:
    """cProfile of one run_one(scenario): the split of its time (s) and call counts."""
    profiler = cProfile.Profile()
    wall = time.perf_counter()
    profiler.enable()
    row = run_one(scenario)
    profiler.disable()
    wall = time.perf_counter() - wall
    stats = pstats.Stats(profiler)
    total = sum(tt for (_, _, tt, _, _) in stats.stats.values())
    _, advance_own, advance_total = _find(stats, "~", "AdvanceTo")
    split = {"outcome": row["outcome"], "wall_s": wall, "profiled_s": total, "AdvanceTo_total_s": advance_total}
    split["AdvanceTo C++ own time (integrator, plant, loggers, events)"] = advance_own
    split["AdvanceTo Python callbacks (the rest of AdvanceTo)"] = advance_total - advance_own
    for (suffix, name), label in {**CALLBACKS, **PHASES}.items():
        calls, _, cumulative = _find(stats, suffix, name)
        split[f"{label} [{calls} calls]"] = cumulative
    return split


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m acrobot_drake.sweep.bench", description=__doc__.splitlines()[0])
    parser.add_argument("--stride", type=int, default=7, help="run every N-th cell of the default grid (7)")
    parser.add_argument("--controllers", default="lqr,mpc", help="comma-separated (lqr,mpc)")
    parser.add_argument("--profile", action="store_true", help="also profile one run per controller and outcome")
    args = parser.parse_args(argv)
    spec = SweepSpec(controllers=args.controllers.split(","))
    base = validate_spec(spec)
    items = work_items(spec)
    sample = items[:: args.stride]
    times: dict[tuple[str, str], list[tuple[float, float]]] = {}
    firsts: dict[tuple[str, str], dict] = {}
    sets = proven_sets(spec, base) if spec.stop_inside_proven_sets else {}

    def scenario_of(item):
        return item_scenario(base, spec.duration, item, item["x0"], lost_angle=spec.lost_angle, proven_sets=sets)

    run_one(scenario_of(items[0]))  # warm the per-process cache
    for item in sample:
        sc = scenario_of(item)
        row = run_one(sc)
        key = (item["controller"], row["outcome"])
        times.setdefault(key, []).append((row["run_wall_s"], row["run_cpu_s"]))
        firsts.setdefault(key, dataclasses.replace(sc))
    print(f"{len(sample)} runs of {spec.duration:g} s from the default grid (every {args.stride}th item), one process")
    print("| controller | outcome | runs | median wall s | median CPU s | runs/s per core (1 / median CPU) |")
    print("|---|---|---|---|---|---|")
    for (controller, outcome), values in sorted(times.items()):
        wall, cpu = np.median(np.asarray(values), axis=0)
        print(f"| {controller} | {outcome} | {len(values)} | {wall:.3f} | {cpu:.3f} | {1.0 / cpu:.1f} |")
    for controller in spec.controllers:
        cpu = [c for (name, _), values in times.items() if name == controller for _, c in values]
        if cpu:
            print(f"{controller}: the sample's mix, {len(cpu)} runs: {len(cpu) / sum(cpu):.2f} runs per CPU-second")
    if args.profile:
        for key, sc in sorted(firsts.items()):
            split = profile_run(sc)
            print(f"\nprofile of one {key[0]} run that {split.pop('outcome')} (x0 = {sc.x0}):")
            for label, value in split.items():
                print(f"  {label}: {value:.4g} s" if isinstance(value, float) else f"  {label}: {value}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
