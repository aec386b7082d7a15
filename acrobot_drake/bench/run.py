"""Benchmark the MPC formulations and peers: ``python -m acrobot_drake.bench``.

One process, one run. First one sequence of states: the states a closed-loop MPC
meets from the scenario's x0 under the torque limit (saturated for part of the
run). Every formulation solves the MPC QP from each state in order (warm starts
allowed, as in a controller), timed per control step around the update of the
program, the solve and the read-out of u_0. Each u_0 is compared with the
reference solve of the same QP (:class:`acrobot_drake.qp.ReferenceMpcProblem`).

Then the state sets (:mod:`acrobot_drake.bench.exact`; ``--no-state-sets`` skips
them): the exact formulation, the project's candidate, on cold random states in
growing boxes around upright, fallen and spinning states, a closed loop whose
estimate is pushed, and the 2.5, 3 and 4 N*m closed loops, one line each with
CPU and wall time, fallbacks and the max error against the reference; DAQP,
PIQP and ProxQP as peers on the same QP.

The ``nmpc`` section (:mod:`acrobot_drake.bench.nmpc`; ``--no-nmpc`` skips it)
times the nonlinear MPC on its own closed-loop run of the scenario and compares
its first inputs with the converged NLP on a few of those states.

Writes into ``--out``: ``bench.json`` (every figure, and the machine),
``bench.md`` (the tables), ``horizon_sweep.png`` (time per step against N) and
``nmpc.md`` (the nmpc section's tables).
Timing is printed here and never asserted by a test.

Exit status: 0 on success, 2 for bad input (one line on stderr), 1 if the run fails.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import os
import platform
import sys
import time
from pathlib import Path

import numpy as np

from acrobot_drake.bench import exact as state_set_bench
from acrobot_drake.bench.nmpc import format_markdown as format_nmpc_markdown
from acrobot_drake.bench.nmpc import nmpc_section
from acrobot_drake.bench.peers import make_peers
from acrobot_drake.budget import check_budget, estimate
from acrobot_drake.checks import ScenarioError
from acrobot_drake.cli import OneLineParser, add_scenario_arguments, output_folder, run_tool, scenario_from_args
from acrobot_drake.comparison import prepare
from acrobot_drake.controllers import make_controller, resolve
from acrobot_drake.design import Design
from acrobot_drake.loop import simulate
from acrobot_drake.qp import (
    ActiveSetMpcProblem,
    ExactMpcQp,
    MpcProblem,
    NaiveMpcProblem,
    ReferenceMpcProblem,
    make_mpc_problem,
)
from acrobot_drake.results.writer import check_output_folder, replace_folder
from acrobot_drake.scenario import validate

DEFAULT_OUT = Path("results") / "bench"
#: The benchmark's scenario unless --scenario says otherwise: the paper's
#: experiment with a 3 N*m motor (saturated for the first ~0.8 s).
DEFAULT_SCENARIO = "torque-limited"
DEFAULT_SWEEP = (25, 50, 100, 200, 400, 800)
#: States per random set of the state-set section, and per set for its peers.
DEFAULT_STATE_SET_COUNT = 50
DEFAULT_STATE_SET_PEERS = 30
#: |u - u_ref| that counts as a correct step, N*m (the exactness bound the project holds the MPC to).
CORRECT_TOLERANCE = 1e-6


@dataclasses.dataclass
class Candidate:
    """One formulation under test: ``solve(x0) -> u_0 | None``, and its kind
    ("project", "drake", "floor" or "peer")."""

    name: str
    kind: str
    make: object  # (design, horizon) -> object with solve(x0) -> float | None


class _FirstInput:
    """Adapts a plan-returning problem (``solve -> U | None``) to u_0; an
    active-set or exact problem is warm-started from its previous solve, as the
    controller does (there from its Context)."""

    def __init__(self, problem):
        self._problem = problem
        self._warm = isinstance(problem, ActiveSetMpcProblem)
        self._exact = isinstance(problem, ExactMpcQp)
        self._working = None  # the exact solver's last working set (the controller keeps it in its Context)

    def solve(self, x0):
        if self._exact:
            U, self._working, info = self._problem.solve(x0, self._working)
            return None if info.fallback else float(U[0])
        U = self._problem.solve(x0, self._problem.last_working) if self._warm else self._problem.solve(x0)
        return None if U is None else float(U[0])


def _exact(design: Design, horizon: int) -> ExactMpcQp:
    return make_mpc_problem(
        design=design, horizon=horizon, terminal_cost="dare", solver="clarabel", formulation="exact"
    )


class _SaturatedLqr:
    def __init__(self, design: Design):
        self._design = design

    def solve(self, x0):
        return self._design.saturated_lqr(x0)


def drake_candidates() -> list[Candidate]:
    """The project's formulations and the saturated-LQR floor, in report order."""
    return [
        Candidate("exact (this project)", "project", lambda d, n: _FirstInput(_exact(d, n))),
        Candidate(
            "sparse, built once (Drake baseline)", "drake", lambda d, n: _FirstInput(MpcProblem(design=d, horizon=n))
        ),
        Candidate(
            "active_set (previous default)",
            "project",
            lambda d, n: _FirstInput(ActiveSetMpcProblem(design=d, horizon=n)),
        ),
        Candidate("naive, rebuilt every step", "drake", lambda d, n: _FirstInput(NaiveMpcProblem(design=d, horizon=n))),
        Candidate("saturated LQR (floor)", "floor", lambda d, n: _SaturatedLqr(d)),
    ]


def with_mpc(scenario, **changes):
    """The scenario running only its ``mpc`` instance, with ``changes`` to that instance's config."""
    _, config = resolve("mpc", scenario.controller_configs)
    configs = {**scenario.controller_configs, "mpc": dataclasses.replace(config, **changes)}
    return validate(dataclasses.replace(scenario, controllers=["mpc"], controller_configs=configs))


def state_sequence(scenario, design: Design) -> np.ndarray:
    """The states (K, 4) of the closed-loop ``mpc`` run of the scenario."""
    controller = make_controller("mpc", design=design, scenario=scenario)
    return simulate(scenario=scenario, controller=controller).x


def reference_inputs(design: Design, horizon: int, states: np.ndarray) -> tuple[np.ndarray, dict]:
    """u_0 of the reference solve per state (NaN where it failed), and facts
    about those plans: how many saturate their first input, the most saturated
    steps in one plan, and how far tight Clarabel alone was from the polished
    plan (max over states and steps, N*m)."""
    problem = ReferenceMpcProblem(design=design, horizon=horizon)
    u = np.full(len(states), np.nan)
    most_saturated, unpolished_error = 0, 0.0
    for i, x in enumerate(states):
        U = problem.solve(x)
        if U is not None:
            u[i] = U[0]
            most_saturated = max(most_saturated, int(np.sum(np.abs(U) >= design.torque_limit - 1e-9)))
            if problem.last_polished:
                unpolished_error = max(unpolished_error, float(np.abs(U - problem.last_unpolished).max()))
    facts = {
        "first_input_saturated": int(np.sum(np.abs(u) >= design.torque_limit - 1e-9)),
        "most_saturated_steps_in_a_plan": most_saturated,
        "clarabel_alone_max_error_Nm": unpolished_error,
    }
    return u, facts


def active_set_iterations(design: Design, horizon: int, states: np.ndarray) -> dict:
    """How many programs the active-set formulation solved per state (warm
    started along the sequence): {iterations: count}, plus its safeguard solves."""
    problem = ActiveSetMpcProblem(design=design, horizon=horizon)
    counts: dict[str, int] = {}
    for x in states:
        problem.solve(x, problem.last_working)
        key = str(problem.last_iterations)
        counts[key] = counts.get(key, 0) + 1
    return {
        "per_state": dict(sorted(counts.items(), key=lambda kv: int(kv[0]))),
        "safeguard_solves": problem.safeguard_solves,
    }


def time_candidate(solver_factory, states: np.ndarray, u_ref: np.ndarray, repeats: int) -> dict:
    """Times one formulation over the state sequence, ``repeats`` times (each
    from a freshly built object, so warm starts begin cold at the first state).

    Returns:
        median/p90/p99/max ms over all timed steps, successes and max |u - u_ref|
        (N*m) from the first repeat, and how many steps were within
        ``CORRECT_TOLERANCE``.
    """
    times, first = [], None
    for r in range(repeats):
        solver = solver_factory()
        inputs = np.full(len(states), np.nan)
        for i, x in enumerate(states):
            start = time.perf_counter()
            u = solver.solve(x)
            times.append(time.perf_counter() - start)
            if u is not None and np.isfinite(u):
                inputs[i] = u
        if r == 0:
            first = inputs
    ms = 1e3 * np.asarray(times)
    ok = np.isfinite(first)
    comparable = ok & np.isfinite(u_ref)
    errors = np.abs(first[comparable] - u_ref[comparable])
    return {
        "median_ms": float(np.median(ms)),
        "p90_ms": float(np.percentile(ms, 90)),
        "p99_ms": float(np.percentile(ms, 99)),
        "max_ms": float(ms.max()),
        "steps": int(len(states)),
        "successes": int(ok.sum()),
        "max_abs_du": float(errors.max()) if errors.size else None,
        "within_tolerance": int(np.sum(errors <= CORRECT_TOLERANCE)),
    }


def _ratios(results: list[dict]) -> None:
    baseline = next((r for r in results if r["kind"] == "drake"), None)
    peers = [r for r in results if r["kind"] == "peer"]
    fastest_peer = min(peers, key=lambda r: r["median_ms"]) if peers else None
    for r in results:
        r["ratio_to_baseline"] = r["median_ms"] / baseline["median_ms"] if baseline else None
        r["ratio_to_fastest_peer"] = r["median_ms"] / fastest_peer["median_ms"] if fastest_peer else None
    for r in results:
        r["fastest_peer"] = fastest_peer["name"] if fastest_peer else None


def machine() -> dict:
    """What the figures were measured on."""
    from importlib.metadata import PackageNotFoundError, version

    try:
        drake_version = version("drake")
    except PackageNotFoundError:
        drake_version = "unknown"
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "drake": drake_version,
        "numpy": np.__version__,
        "platform": platform.platform(),
    }


def run_benchmark(
    *,
    scenario,
    horizon: int,
    repeats: int,
    sweep: tuple[int, ...],
    sweep_stride: int,
    peers: bool,
    closed_loop: bool,
    nmpc: bool = False,
    state_sets: int = 0,
    state_set_peers: int = 0,
    log=print,
) -> dict:
    """Runs the whole benchmark and returns its figures (see the module docstring).

    Args:
        nmpc: also run the ``nmpc`` section (:mod:`acrobot_drake.bench.nmpc`), under ``report["nmpc"]``.
        state_sets: states per random set of the state-set section (:mod:`acrobot_drake.bench.exact`), under
            ``report["state_sets"]``; 0 skips it.
        state_set_peers: states per set for its peers (DAQP, PIQP, ProxQP); 0: no peers.
    """
    scenario, design, _ = prepare(with_mpc(scenario, horizon=horizon, formulation="exact", terminal_cost="dare"))
    log(f"state sequence: closed-loop mpc, {scenario.duration:g} s, torque limit {scenario.torque_limit:g} N*m")
    states = state_sequence(scenario, design)
    report = {
        "machine": machine(),
        "scenario": scenario.name,
        "torque_limit_Nm": scenario.torque_limit,
        "horizon": horizon,
        "dt_s": scenario.dt,
        "repeats": repeats,
        "correct_tolerance_Nm": CORRECT_TOLERANCE,
    }
    log(f"reference solves (N = {horizon}, {len(states)} states)")
    u_ref, facts = reference_inputs(design, horizon, states)
    report["states"] = len(states)
    report["states_first_input_saturated"] = facts["first_input_saturated"]
    report["most_saturated_steps_in_a_plan"] = facts["most_saturated_steps_in_a_plan"]
    report["reference_clarabel_alone_max_error_Nm"] = facts["clarabel_alone_max_error_Nm"]
    report["reference_failures"] = int(np.sum(~np.isfinite(u_ref)))
    report["active_set_iterations"] = active_set_iterations(design, horizon, states)
    candidates = drake_candidates()
    skipped: list[tuple[str, str]] = []
    peer_classes = []
    if peers:
        built, skipped = make_peers(design=design, horizon=horizon)
        peer_classes = [type(p) for p in built]
        candidates += [
            Candidate(cls.name, "peer", lambda d, n, cls=cls: cls(design=d, horizon=n)) for cls in peer_classes
        ]
    else:
        skipped = [("peers", "--no-peers")]
    for name, reason in skipped:
        log(f"skipped {name}: {reason}")
    results = []
    for c in candidates:
        log(f"timing {c.name} ({repeats} x {len(states)} steps)")
        row = {
            "name": c.name,
            "kind": c.kind,
            **time_candidate(lambda c=c: c.make(design, horizon), states, u_ref, repeats),
        }
        results.append(row)
        log(f"  median {row['median_ms']:.3f} ms, p99 {row['p99_ms']:.3f} ms, max |du| {row['max_abs_du']}")
    _ratios(results)
    report["formulations"] = results
    report["skipped"] = [{"name": n, "reason": r} for n, r in skipped]

    if sweep:
        sweep_states = states[::sweep_stride]
        report["sweep"] = {"horizons": list(sweep), "states": len(sweep_states), "results": {}}
        for n in sweep:
            log(f"horizon sweep: N = {n} ({len(sweep_states)} states)")
            ref_n, _ = reference_inputs(design, n, sweep_states)
            for c in candidates:
                row = time_candidate(lambda c=c, n=n: c.make(design, n), sweep_states, ref_n, 1)
                report["sweep"]["results"].setdefault(c.name, []).append({"horizon": n, **row})
    if closed_loop:
        report["closed_loop"] = []
        for formulation in ("exact", "active_set", "sparse"):
            sc = with_mpc(scenario, formulation=formulation, horizon=horizon)
            controller = make_controller("mpc", design=design, scenario=sc)
            log(f"closed loop: mpc ({formulation}), {sc.duration:g} s simulated")
            start = time.perf_counter()
            run = simulate(scenario=sc, controller=controller)
            wall = time.perf_counter() - start
            simulated = sc.num_steps * sc.dt
            report["closed_loop"].append(
                {
                    "formulation": formulation,
                    "simulated_s": simulated,
                    "wall_s": wall,
                    "real_time_factor": simulated / wall,
                    "controller_median_ms": float(1e3 * np.median(run.solve_time)),
                    "fallbacks": int(run.fallback.sum()),
                }
            )
    if state_sets:
        report["state_sets"] = state_set_bench.run(
            design=design,
            horizon=horizon,
            count=state_sets,
            seed=scenario.seed,
            peers=state_set_peers > 0,
            duration=scenario.duration,
            peer_states=state_set_peers,
            log=log,
        )
    if nmpc:
        report["nmpc"] = nmpc_section(scenario=scenario, design=design, repeats=repeats, log=log)
    return report


def _fmt(v, digits=3) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.{digits}g}"
    return str(v)


def format_markdown(report: dict) -> str:
    m = report["machine"]
    lines = [
        f"Machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, Drake {m['drake']}, numpy {m['numpy']}.",
        f"Scenario {report['scenario']!r}: N = {report['horizon']}, dt = {report['dt_s']:g} s, "
        f"|u| <= {report['torque_limit_Nm']:g} N*m; {report['states']} closed-loop states, "
        f"{report['states_first_input_saturated']} with a saturated first input, at most "
        f"{report['most_saturated_steps_in_a_plan']} saturated steps in one plan; {report['repeats']} repeats.",
        "Reference: Clarabel at 1e-12 on the sparse program, polished (Clarabel alone was off by up to "
        f"{report['reference_clarabel_alone_max_error_Nm']:.2g} N·m). active_set programs per step: "
        + ", ".join(f"{k}: {v} states" for k, v in report["active_set_iterations"]["per_state"].items())
        + f"; safeguard solves: {report['active_set_iterations']['safeguard_solves']}.",
        "",
        "| formulation | median ms | p90 ms | p99 ms | max ms | solved | max \\|u - u_ref\\| (N·m) | "
        "within 1e-6 | × baseline | × fastest peer |",
        "|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in report["formulations"]:
        lines.append(
            f"| {r['name']} | {r['median_ms']:.3f} | {r['p90_ms']:.3f} | {r['p99_ms']:.3f} | {r['max_ms']:.3f} | "
            f"{r['successes']}/{r['steps']} | {_fmt(r['max_abs_du'], 2)} | {r['within_tolerance']}/{r['steps']} | "
            f"{_fmt(r['ratio_to_baseline'])} | {_fmt(r['ratio_to_fastest_peer'])} |"
        )
    for s in report.get("skipped", []):
        lines.append(f"\nSkipped {s['name']}: {s['reason']}.")
    if "sweep" in report:
        sw = report["sweep"]
        lines += ["", f"Median (p99) ms per step against the horizon N, {sw['states']} states:", ""]
        lines.append("| formulation | " + " | ".join(f"N = {n}" for n in sw["horizons"]) + " |")
        lines.append("|---|" + "---:|" * len(sw["horizons"]))
        for name, rows in sw["results"].items():
            cells = [f"{r['median_ms']:.3g} ({r['p99_ms']:.3g})" for r in rows]
            lines.append(f"| {name} | " + " | ".join(cells) + " |")
    if "closed_loop" in report:
        lines += ["", "| closed loop | simulated s | wall s | real-time factor | controller median ms | fallbacks |"]
        lines.append("|---|---:|---:|---:|---:|---:|")
        for r in report["closed_loop"]:
            lines.append(
                f"| mpc ({r['formulation']}) | {r['simulated_s']:g} | {r['wall_s']:.2f} | "
                f"{r['real_time_factor']:.2f} | {r['controller_median_ms']:.3f} | {r['fallbacks']} |"
            )
    text = "\n".join(lines) + "\n"
    if "state_sets" in report:
        text += "\n" + state_set_bench.format_markdown(report["state_sets"])
    return text


def plot_sweep(report: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    sw = report["sweep"]
    fig, ax = plt.subplots(figsize=(9.5, 4.8), layout="constrained")
    for name, rows in sw["results"].items():
        N = [r["horizon"] for r in rows]
        line = ax.plot(N, [r["median_ms"] for r in rows], "o-", label=f"{name} (median)")[0]
        ax.plot(N, [r["p99_ms"] for r in rows], ":", color=line.get_color(), linewidth=1)
    ax.axhline(report["dt_s"] * 1e3, color="k", linewidth=0.8)
    ax.text(sw["horizons"][0], report["dt_s"] * 1e3 * 1.1, "control period", fontsize=8)
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xticks(sw["horizons"], [str(n) for n in sw["horizons"]])
    ax.minorticks_off()
    ax.set_xlabel("horizon N (steps)")
    ax.set_ylabel("time per control step (ms)")
    m = report["machine"]
    ax.set_title(
        f"MPC step time vs horizon, |u| <= {report['torque_limit_Nm']:g} N·m; dotted: p99\n"
        f"{m['cpu']}, {m['cores']} cores",
        fontsize=9,
    )
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.savefig(path, dpi=110)
    plt.close(fig)


#: The file that marks a folder as a benchmark result.
BENCH_SIGNATURE = "bench.json"


def write_report(report: dict, out_dir: Path) -> list[Path]:
    """Replaces ``out_dir`` with bench.json, bench.md, (with a sweep) horizon_sweep.png and (with the
    nmpc section) nmpc.md, all or nothing."""
    names = ["bench.json", "bench.md"] + (["horizon_sweep.png"] if "sweep" in report else [])
    names += ["nmpc.md"] if "nmpc" in report else []

    def fill(folder: Path) -> None:
        (folder / "bench.json").write_text(json.dumps(report, indent=2, allow_nan=False) + "\n")
        (folder / "bench.md").write_text(format_markdown(report))
        if "sweep" in report:
            plot_sweep(report, folder / "horizon_sweep.png")
        if "nmpc" in report:
            (folder / "nmpc.md").write_text(format_nmpc_markdown(report["nmpc"]))

    replace_folder(out_dir, fill, signature=BENCH_SIGNATURE)
    return [Path(out_dir) / name for name in names]


def _horizons(text: str) -> tuple[int, ...]:
    try:
        values = tuple(int(v) for v in text.split(",") if v.strip())
    except ValueError:
        raise argparse.ArgumentTypeError(f"horizons must be comma-separated integers, got {text!r}") from None
    if not values or any(v < 1 for v in values):
        raise argparse.ArgumentTypeError(f"horizons must be integers >= 1, got {text!r}")
    return values


def _non_negative_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}") from None
    if value < 0:
        raise argparse.ArgumentTypeError(f"expected an integer >= 0, got {text!r}")
    return value


def _positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected an integer >= 1, got {text!r}")
    return value


def build_parser() -> argparse.ArgumentParser:
    parser = OneLineParser(
        prog="python -m acrobot_drake.bench",
        description=(
            "Time the MPC's formulations (this project's exact solver, Drake's sparse baseline, the previous "
            "active set, the naive rebuilt program), saturated LQR and installed peers (cvxpy + Clarabel, do-mpc) "
            "on one sequence of closed-loop states, check every input against a reference solve, sweep the "
            "horizon, measure the closed loop's real-time factor, and time the exact solver with DAQP, PIQP and "
            "ProxQP as peers on state sets beyond the closed loop (cold boxes, fallen, spinning, pushed, the "
            "2.5/3/4 N*m loops)."
        ),
        epilog="Writes bench.json, bench.md, horizon_sweep.png and nmpc.md into --out. Peers: pip install -e "
        "'.[bench]' (cvxpy, do-mpc, PIQP, ProxQP; DAQP is a dependency).",
    )
    parser.add_argument(
        "--out", type=output_folder, default=DEFAULT_OUT, metavar="DIR", help=f"output folder ({DEFAULT_OUT})"
    )
    # The scenario: by default DEFAULT_SCENARIO; every value is the scenario's unless a flag sets it.
    add_scenario_arguments(
        parser,
        horizon_help="horizon N of the MPC QP (default: the scenario's mpc horizon, 200 in every shipped one)",
        controllers=False,
    )
    parser.add_argument("--repeats", type=_positive_int, default=3, metavar="R", help="passes over the states (3)")
    parser.add_argument(
        "--sweep",
        type=_horizons,
        default=DEFAULT_SWEEP,
        metavar="LIST",
        help=f"horizons of the sweep (default {','.join(map(str, DEFAULT_SWEEP))})",
    )
    parser.add_argument(
        "--sweep-stride", type=_positive_int, default=5, metavar="K", help="sweep every K-th state (default 5)"
    )
    parser.add_argument("--no-sweep", action="store_true", help="skip the horizon sweep")
    parser.add_argument("--no-peers", action="store_true", help="skip cvxpy and do-mpc")
    parser.add_argument("--no-closed-loop", action="store_true", help="skip the real-time-factor runs")
    parser.add_argument(
        "--no-nmpc", action="store_true", help="skip the nmpc section (time per step, QP iterations, resets, |du|)"
    )
    parser.add_argument("--no-state-sets", action="store_true", help="skip the state-set section")
    parser.add_argument(
        "--state-set-count",
        type=_positive_int,
        default=DEFAULT_STATE_SET_COUNT,
        metavar="K",
        help=f"states per random state set ({DEFAULT_STATE_SET_COUNT})",
    )
    parser.add_argument(
        "--state-set-peers",
        type=_non_negative_int,
        default=DEFAULT_STATE_SET_PEERS,
        metavar="K",
        help=f"states per set for DAQP, PIQP and ProxQP ({DEFAULT_STATE_SET_PEERS}; 0: none)",
    )
    return parser


def bench_scenario(args: argparse.Namespace):
    """(scenario, horizon) the benchmark runs: the scenario's own values unless
    a flag was given (DEFAULT_SCENARIO when no --scenario).

    Raises:
        ScenarioError: a bad value, or a scenario with no torque limit.
    """
    if args.scenario is None:
        args = argparse.Namespace(**{**vars(args), "scenario": DEFAULT_SCENARIO})
    scenario = scenario_from_args(args)
    if not math.isfinite(scenario.torque_limit):
        raise ScenarioError(
            f"scenario {scenario.name!r} has no torque limit, so the MPC is the LQR and there is nothing to "
            "benchmark; give --torque-limit NM"
        )
    _, mpc_config = resolve("mpc", scenario.controller_configs)
    return scenario, (args.horizon if args.horizon is not None else mpc_config.horizon)


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        scenario, horizon = bench_scenario(args)
        check_budget(estimate(with_mpc(scenario, horizon=horizon)), force=args.force, prog=parser.prog)
        check_output_folder(args.out, signature=BENCH_SIGNATURE)
    except ScenarioError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2

    def log(message: str) -> None:
        print(message, file=sys.stderr, flush=True)

    # The reference solve tries Clarabel at 1e-12 first, which Drake reports
    # at INFO level each time it stops short ("InsufficientProgress") before
    # the fallback and polish take over; the report counts what matters.
    import logging

    logging.getLogger("drake").setLevel(logging.WARNING)

    try:
        report = run_benchmark(
            scenario=scenario,
            horizon=horizon,
            repeats=args.repeats,
            sweep=() if args.no_sweep else args.sweep,
            sweep_stride=args.sweep_stride,
            peers=not args.no_peers,
            closed_loop=not args.no_closed_loop,
            nmpc=not args.no_nmpc,
            state_sets=0 if args.no_state_sets else args.state_set_count,
            state_set_peers=args.state_set_peers,
            log=log,
        )
        paths = write_report(report, args.out)
    except Exception as e:
        print(f"{parser.prog}: error: the benchmark failed: {type(e).__name__}: {e}", file=sys.stderr)
        return 1
    print(format_markdown(report))
    if "nmpc" in report:
        print(format_nmpc_markdown(report["nmpc"]))
    print("wrote " + ", ".join(str(p) for p in paths), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(run_tool(main, prog="python -m acrobot_drake.bench"))
