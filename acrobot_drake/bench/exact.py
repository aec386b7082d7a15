"""Time the exact MPC (:mod:`acrobot_drake.qp.exact`) and its peers per state set: the state-set section of
``python -m acrobot_drake.bench`` (:func:`run`, :func:`format_markdown`), and on its own
``python -m acrobot_drake.bench.exact`` (printed only).

For every state set of :mod:`acrobot_drake.bench.state_sets` (closed loops at 2.5, 3 and 4 N*m and a pushed
closed loop solved warm, in order; random boxes around upright, fallen and spinning states solved cold) prints
one line: median / p99 / max CPU time (``time.process_time``) and wall time per solve in ms, fallbacks, and the
max |u_0 - u_ref| in N*m against the reference solve (:class:`acrobot_drake.qp.ReferenceMpcProblem`), over the
states where the reference was polished and certified (the others are counted). Then the peers, cold, on the same
condensed pre-stabilised QP, on a subsample of each set: DAQP (a dependency), PIQP and ProxQP (the ``bench``
extra; skipped, with the reason, when absent).

Then the grid (:func:`grid`): cold boxes, fallen and spinning states at every horizon N in {25, 100, 400, 800}
and torque limit in {1, 3, 10} N*m, one line per cell with CPU median / p99 / max, fallbacks and recomputed
certificates (``--grid-count``, 10 states per kind and cell by default; ``--grid-only`` for the grid alone)::

    python -m acrobot_drake.bench.exact --grid-only --grid-count 40

The machine is shared: the figures are noisy. Nothing here is asserted by a test.
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

from acrobot_drake.bench.state_sets import (
    BOX_FACTORS,
    box_states,
    closed_loop_states,
    fallen_states,
    pushed_sequence,
    spinning_states,
)
from acrobot_drake.qp.exact import ExactMpcQp


def exact_qp_for(design, horizon: int, torque_limit: float) -> ExactMpcQp:
    """The ``mpc`` kind's exact solver for a project ``Design`` under a torque limit (its data read from the
    sparse MathematicalProgram, as the controller builds it)."""
    from acrobot_drake.qp import make_mpc_problem

    return make_mpc_problem(
        design=dataclasses.replace(design, torque_limit=float(torque_limit)),
        horizon=horizon,
        terminal_cost="dare",
        solver="clarabel",
        formulation="exact",
    )


def state_sets(
    rng: np.random.Generator, count: int, closed_loop_duration: float
) -> list[tuple[str, float, bool, np.ndarray]]:
    """(name, torque limit N*m, warm?, states) per set."""
    sets = []
    for limit in (2.5, 3.0, 4.0):
        sets.append((f"closed loop {limit:g} N*m (warm)", limit, True, closed_loop_states(limit, closed_loop_duration)))
    pushed, _ = pushed_sequence(sets[1][3], rng, pushes=max(1, len(sets[1][3]) // 25))
    sets.append(("closed loop 3 N*m, pushed (warm)", 3.0, True, pushed))
    for factor in BOX_FACTORS:
        sets.append((f"box x{factor} (cold)", 3.0, False, box_states(rng, count, factor)))
    sets.append(("fallen (cold)", 3.0, False, fallen_states(rng, count)))
    sets.append(("spinning <= 100 rad/s (cold)", 3.0, False, spinning_states(rng, count)))
    for limit in (1.0, 10.0):
        sets.append((f"box x3 at {limit:g} N*m (cold)", limit, False, box_states(rng, count, 3)))
    return sets


def reference_first_inputs(design, horizon: int, limit: float, states: np.ndarray) -> np.ndarray:
    """u_0 of the reference solve per state; NaN where it failed or its polish did not certify."""
    from acrobot_drake.qp import ReferenceMpcProblem

    problem = ReferenceMpcProblem(design=dataclasses.replace(design, torque_limit=limit), horizon=horizon)
    out = np.full(len(states), np.nan)
    for i, x in enumerate(states):
        U = problem.solve(x)
        if U is not None and problem.last_polished:
            out[i] = U[0]
    return out


def _stats(cpu: list[float], wall: list[float]) -> dict:
    c, w = 1e3 * np.asarray(cpu), 1e3 * np.asarray(wall)
    return {
        "cpu_median_ms": float(np.median(c)),
        "cpu_p99_ms": float(np.percentile(c, 99)),
        "cpu_max_ms": float(c.max()),
        "wall_median_ms": float(np.median(w)),
        "wall_p99_ms": float(np.percentile(w, 99)),
        "wall_max_ms": float(w.max()),
    }


def time_exact(qp: ExactMpcQp, states: np.ndarray, warm: bool, u_ref: np.ndarray) -> tuple[dict, np.ndarray]:
    """Solves every state (warm along the sequence if ``warm``), timed per solve.

    Returns:
        (figures, u_0 per state in N*m, NaN on a fallback).
    """
    cpu, wall, u0 = [], [], np.full(len(states), np.nan)
    fallbacks, iterations, methods = 0, [], {}
    working = None
    for i, x in enumerate(states):
        c0, w0 = time.process_time(), time.perf_counter()
        U, working_new, info = qp.solve(x, working if warm else None)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
        working = working_new
        fallbacks += int(info.fallback)
        iterations.append(info.iterations)
        methods[info.method] = methods.get(info.method, 0) + 1
        if U is not None:
            u0[i] = U[0]
    ok = np.isfinite(u_ref) & np.isfinite(u0)
    err = np.abs(u0[ok] - u_ref[ok])
    figures = {
        **_stats(cpu, wall),
        "fallbacks": fallbacks,
        "max_error_Nm": float(err.max()) if err.size else None,
        "compared": int(ok.sum()),
        "max_iterations": int(max(iterations)),
        "methods": methods,
    }
    return figures, u0


#: Cold states per kind and cell of the grid in the benchmark's default run (a few seconds in all).
GRID_COUNT = 10
#: The grid of :func:`grid`: horizons and torque limits (N*m) the exact MPC is held to, and its cold state kinds.
GRID_HORIZONS = (25, 100, 400, 800)
GRID_LIMITS = (1.0, 3.0, 10.0)
GRID_KINDS = ("boxes", "fallen", "spinning")


def grid_states(rng: np.random.Generator, kind: str, count: int) -> np.ndarray:
    """Cold states of one grid kind, (count, 4): "boxes" (the boxes of ``BOX_FACTORS`` in equal shares, smallest
    first), "fallen" or "spinning" (:mod:`acrobot_drake.bench.state_sets`)."""
    if kind == "boxes":
        shares = np.array_split(np.arange(count), len(BOX_FACTORS))
        return np.vstack([box_states(rng, len(part), factor) for part, factor in zip(shares, BOX_FACTORS, strict=True)])
    if kind == "fallen":
        return fallen_states(rng, count)
    if kind == "spinning":
        return spinning_states(rng, count)
    raise ValueError(f"unknown grid kind {kind!r}; choose from {GRID_KINDS}")


def grid(
    *,
    design,
    count: int,
    seed: int,
    horizons=GRID_HORIZONS,
    limits=GRID_LIMITS,
    kinds=GRID_KINDS,
    reference_states: int = 0,
    log=print,
) -> dict:
    """Cold solves of ``count`` states of every kind at every (horizon, limit): one line per cell.

    Each answer's certificate is recomputed here (``qp.certified(qp.kkt(...))``, the full QP's KKT conditions)
    and counted as ``uncertified`` if it fails; a fallback is an answer without a plan. On the first
    ``reference_states`` states of a cell the reference solve runs too (slow at N = 800: seconds per state).

    Returns:
        {"count", "seed", "cells": [per cell: horizon, limit_Nm, kind, states, the figures of :func:`_stats`,
        fallbacks, uncertified, max_iterations, methods, max_error_Nm (None without a compared state),
        compared]}, and the totals "solves", "fallbacks", "uncertified", "cpu_max_ms".
    """
    log(
        f"grid: {count} cold states per kind at N in {list(horizons)} and limits {list(limits)} N*m; "
        "ms per solve as median p99 max"
    )
    cells = []
    for horizon in horizons:
        for limit in limits:
            qp = exact_qp_for(design, horizon, limit)
            for kind in kinds:
                rng = np.random.default_rng([seed, horizon, int(round(limit * 1000)), kinds.index(kind)])
                states = grid_states(rng, kind, count)
                qp.solve(states[0])
                cpu, wall, u0 = [], [], np.full(len(states), np.nan)
                fallbacks = uncertified = 0
                iterations, methods = [], {}
                for i, x in enumerate(states):
                    c0, w0 = time.process_time(), time.perf_counter()
                    U, working, info = qp.solve(x)
                    wall.append(time.perf_counter() - w0)
                    cpu.append(time.process_time() - c0)
                    fallbacks += int(info.fallback)
                    iterations.append(info.iterations)
                    methods[info.method] = methods.get(info.method, 0) + 1
                    if U is not None:
                        u0[i] = U[0]
                        uncertified += int(not qp.certified(qp.kkt(x, U, working)))
                k = min(reference_states, len(states))
                u_ref = reference_first_inputs(design, horizon, limit, states[:k]) if k else np.empty(0)
                ok = np.isfinite(u_ref) & np.isfinite(u0[:k])
                err = np.abs(u0[:k][ok] - u_ref[ok])
                cell = {
                    "horizon": horizon,
                    "limit_Nm": limit,
                    "kind": kind,
                    "states": len(states),
                    **_stats(cpu, wall),
                    "fallbacks": fallbacks,
                    "uncertified": uncertified,
                    "max_iterations": int(max(iterations)),
                    "methods": methods,
                    "max_error_Nm": float(err.max()) if err.size else None,
                    "compared": int(ok.sum()),
                }
                cells.append(cell)
                err_text = "-" if cell["max_error_Nm"] is None else f"{cell['max_error_Nm']:.1e}"
                log(
                    f"N {horizon:4d} {limit:4g} N*m {kind:<9} cpu {cell['cpu_median_ms']:7.3f} "
                    f"{cell['cpu_p99_ms']:7.3f} {cell['cpu_max_ms']:7.3f} | fallbacks {fallbacks} | uncertified "
                    f"{uncertified} | max it {cell['max_iterations']} | err {err_text} ({cell['compared']}/{k}) | "
                    f"methods {methods}"
                )
    return {
        "count": count,
        "seed": seed,
        "horizons": list(horizons),
        "limits_Nm": list(limits),
        "kinds": list(kinds),
        "reference_states": reference_states,
        "cells": cells,
        "solves": sum(c["states"] for c in cells),
        "fallbacks": sum(c["fallbacks"] for c in cells),
        "uncertified": sum(c["uncertified"] for c in cells),
        "cpu_max_ms": max(c["cpu_max_ms"] for c in cells),
    }


class _CondensedPeer:
    """A peer QP solver on the condensed pre-stabilised QP: min w |v|^2 s.t. -limit <= F x0 + L v <= limit."""

    name = "?"

    def __init__(self, qp: ExactMpcQp):
        self.L, self.F = qp.condensed()
        self.limit, self.w, self.N = qp.limit, qp.weight, qp.horizon
        self.H = 2.0 * self.w * np.eye(self.N)

    def first_input(self, x0: np.ndarray) -> float | None:
        f = self.F @ x0
        v = self._solve(self.limit - f, -self.limit - f)
        return None if v is None else float(f[0] + v[0])  # L[0] = e_0: u_0 = f_0 + v_0


class DaqpPeer(_CondensedPeer):
    name = "DAQP (condensed, dual active set)"

    def _solve(self, upper, lower):
        import daqp

        v, _, flag, _ = daqp.solve(self.H, np.zeros(self.N), self.L, upper, lower)
        return v if flag == 1 else None


class PiqpPeer(_CondensedPeer):
    name = "PIQP (condensed, dense, 1e-10)"

    def _solve(self, upper, lower):
        import piqp

        solver = piqp.DenseSolver()
        solver.settings.eps_abs = 1e-10
        solver.settings.eps_rel = 1e-10
        solver.setup(self.H, np.zeros(self.N), None, None, np.asfortranarray(self.L), lower, upper)
        status = solver.solve()
        return np.asarray(solver.result.x) if status == piqp.PIQP_SOLVED else None


class ProxqpPeer(_CondensedPeer):
    name = "ProxQP (condensed, dense, 1e-10, 1000 it)"

    def _solve(self, upper, lower):
        import proxsuite

        qp = proxsuite.proxqp.dense.QP(self.N, 0, self.N)
        qp.settings.eps_abs = 1e-10
        qp.settings.max_iter = 1000  # its default, 10^4, took up to 30 s per solve here
        qp.init(self.H, np.zeros(self.N), None, None, self.L, lower, upper)
        qp.solve()
        if qp.results.info.status != proxsuite.proxqp.QPSolverOutput.PROXQP_SOLVED:
            return None
        return np.asarray(qp.results.x)


def available_peers() -> tuple[list[type], list[tuple[str, str]]]:
    """(the peer classes whose module imports, [(name, why not) for the others])."""
    peers, skipped = [], []
    for cls, module in ((DaqpPeer, "daqp"), (PiqpPeer, "piqp"), (ProxqpPeer, "proxsuite")):
        try:
            __import__(module)
        except ImportError as e:
            skipped.append((cls.name, f"{module} is not installed ({e}); pip install -e '.[bench]'"))
            continue
        peers.append(cls)
    return peers, skipped


def time_peer(peer: _CondensedPeer, states: np.ndarray, u_ref: np.ndarray, u_exact: np.ndarray) -> dict:
    """Cold solves of every state, timed; errors against the reference (where it certified) and against the
    exact solver's certified u_0 (every state it solved: also where the reference did not certify)."""
    cpu, wall, u0, failures = [], [], np.full(len(states), np.nan), 0
    for i, x in enumerate(states):
        c0, w0 = time.process_time(), time.perf_counter()
        u = peer.first_input(x)
        wall.append(time.perf_counter() - w0)
        cpu.append(time.process_time() - c0)
        if u is None:
            failures += 1
        else:
            u0[i] = u
    ok = np.isfinite(u_ref) & np.isfinite(u0)
    err = np.abs(u0[ok] - u_ref[ok])
    both = np.isfinite(u_exact) & np.isfinite(u0)
    off = np.abs(u0[both] - u_exact[both])
    return {
        **_stats(cpu, wall),
        "fallbacks": failures,
        "max_error_Nm": float(err.max()) if err.size else None,
        "max_from_exact_Nm": float(off.max()) if off.size else None,
    }


def _line(name: str, r: dict, width: int) -> str:
    err = "-" if r["max_error_Nm"] is None else f"{r['max_error_Nm']:.1e}"
    return (
        f"{name:<{width}} cpu {r['cpu_median_ms']:7.3f} {r['cpu_p99_ms']:7.3f} {r['cpu_max_ms']:7.3f} | "
        f"wall {r['wall_median_ms']:7.3f} {r['wall_p99_ms']:7.3f} {r['wall_max_ms']:7.3f} | "
        f"fallbacks {r['fallbacks']:3d} | max err {err}"
    )


def run(
    *,
    design,
    horizon: int,
    count: int,
    seed: int,
    peers: bool,
    duration: float,
    peer_states: int,
    grid_count: int = GRID_COUNT,
    grid_reference: int = 0,
    log=print,
) -> dict:
    """Every state set's line for the exact solver and (``peers``) its peers on a subsample, then the grid
    (:func:`grid`, ``grid_count`` states per kind and cell; 0 skips it) under ``report["grid"]``.

    Args:
        design: the linear model and weights (its torque limit is replaced per set).
        horizon: N. count: states per random set. seed: of the random sets and the pushes.
        duration: s, of each closed loop. peer_states: states per set for the peers (every k-th).
        grid_reference: states per grid cell also solved by the reference (slow at long horizons).

    Returns:
        {"horizon", "count", "seed", "peer_states", "sets": [per set: name, limit_Nm, states, the figures of
        :func:`time_exact`, reference_uncertified, peers: [figures of :func:`time_peer` and name]],
        "skipped_peers": [{name, reason}]}.
    """
    rng = np.random.default_rng(seed)
    log(f"state sets: N = {horizon}; ms per solve as median p99 max; max err = max |u0 - u_ref| N*m")
    sets = state_sets(rng, count, duration)
    width = max(len(s[0]) for s in sets) + 2
    peer_classes, skipped = available_peers() if peers else ([], [("peers", "not requested")])
    for name, reason in skipped:
        log(f"skipped {name}: {reason}")
    report = {
        "horizon": horizon,
        "count": count,
        "seed": seed,
        "peer_states": peer_states,
        "sets": [],
        "skipped_peers": [{"name": n, "reason": r} for n, r in skipped],
    }
    for name, limit, warm, states in sets:
        qp = exact_qp_for(design, horizon, limit)
        qp.solve(states[0])  # load the compiled loops (numba caches them on disk) outside the timing
        u_ref = reference_first_inputs(design, horizon, limit, states)
        r, u_exact = time_exact(qp, states, warm, u_ref)
        r.update(
            name=name,
            limit_Nm=limit,
            warm=warm,
            states=len(states),
            reference_uncertified=int(np.sum(~np.isfinite(u_ref))),
        )
        log(_line(name, r, width) + f" | {r['compared']}/{len(states)} compared | methods {r['methods']}")
        r["peers"] = []
        stride = max(1, -(-len(states) // max(1, peer_states)))  # ceil: at most peer_states states
        sub, sub_ref, sub_exact = states[::stride], u_ref[::stride], u_exact[::stride]
        for cls in peer_classes:
            p = time_peer(cls(qp), sub, sub_ref, sub_exact)
            p.update(name=cls.name, states=len(sub))
            r["peers"].append(p)
            off = "-" if p["max_from_exact_Nm"] is None else f"{p['max_from_exact_Nm']:.1e}"
            log("  " + _line(cls.name, p, width - 2) + f" | vs exact {off} | {len(sub)} states")
        report["sets"].append(r)
    if grid_count > 0:
        report["grid"] = grid(design=design, count=grid_count, seed=seed, reference_states=grid_reference, log=log)
    return report


def format_markdown(report: dict) -> str:
    """The state-set table (one line per set, then each peer's line under it), Markdown."""
    lines = [
        f"State sets, N = {report['horizon']}: the exact MPC (`formulation: exact`), warm along the closed loops "
        f"and cold elsewhere ({report['count']} states per random set, seed {report['seed']}); peers cold on "
        f"every k-th state of a set (up to {report['peer_states']}), on the same condensed pre-stabilised QP. "
        "ms per solve, CPU (process time) and wall; max err = max \\|u₀ − u_ref\\| (N·m) over the states where "
        "the reference solve certified its plan (compared: on how many); from exact: a peer's "
        "max \\|u₀ − u₀ of exact\\| (N·m) over the states both solved; "
        "fallbacks: no certified plan (peers: the solver reported a failure).",
        "",
        "| state set | solver | N·m | states | CPU median | CPU p99 | CPU max | wall median | wall p99 | wall max "
        "| fallbacks | max err (N·m) | compared | from exact (N·m) |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]

    def row(set_name, solver, limit, states, r, compared):
        err = "-" if r["max_error_Nm"] is None else f"{r['max_error_Nm']:.1e}"
        off = r.get("max_from_exact_Nm", "-")
        off = "-" if off is None else (off if isinstance(off, str) else f"{off:.1e}")
        return (
            f"| {set_name} | {solver} | {limit:g} | {states} | {r['cpu_median_ms']:.3f} | {r['cpu_p99_ms']:.3f} | "
            f"{r['cpu_max_ms']:.3f} | {r['wall_median_ms']:.3f} | {r['wall_p99_ms']:.3f} | {r['wall_max_ms']:.3f} "
            f"| {r['fallbacks']} | {err} | {compared} | {off} |"
        )

    for s in report["sets"]:
        lines.append(row(s["name"], "exact", s["limit_Nm"], s["states"], s, s["compared"]))
        for p in s["peers"]:
            lines.append(row("", p["name"], s["limit_Nm"], p["states"], p, "-"))
    for s in report["skipped_peers"]:
        lines.append(f"\nSkipped {s['name']}: {s['reason']}.")
    if "grid" in report:
        lines += ["", format_grid_markdown(report["grid"]).rstrip("\n")]
    return "\n".join(lines) + "\n"


def format_grid_markdown(g: dict) -> str:
    """The grid's table (one line per horizon, limit and kind), Markdown."""
    lines = [
        f"Grid: the exact MPC solved cold on {g['count']} states per kind at every horizon N and torque limit "
        f"(seed {g['seed']}): boxes = the four boxes around upright in equal shares, fallen, spinning. "
        f"{g['solves']} solves, {g['fallbacks']} fallbacks, {g['uncertified']} answers whose certificate failed "
        f"when recomputed; CPU max {g['cpu_max_ms']:.2f} ms. ms per solve (process time).",
        "",
        "| N | N·m | states | CPU median | CPU p99 | CPU max | wall max | fallbacks | max iterations "
        "| max err (N·m) | compared |",
        "|---:|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for c in g["cells"]:
        err = "-" if c["max_error_Nm"] is None else f"{c['max_error_Nm']:.1e}"
        lines.append(
            f"| {c['horizon']} | {c['limit_Nm']:g} | {c['kind']} ({c['states']}) | {c['cpu_median_ms']:.3f} | "
            f"{c['cpu_p99_ms']:.3f} | {c['cpu_max_ms']:.3f} | {c['wall_max_ms']:.3f} | {c['fallbacks']} | "
            f"{c['max_iterations']} | {err} | {c['compared']} |"
        )
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--horizon", type=int, default=200)
    parser.add_argument("--count", type=int, default=100, help="states per random set")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=5.0, help="closed-loop length, s")
    parser.add_argument("--no-peers", action="store_true")
    parser.add_argument("--peer-states", type=int, default=50, help="states per set for the peers (a subsample)")
    parser.add_argument(
        "--grid-count",
        type=int,
        default=GRID_COUNT,
        help=f"cold states per kind in each cell of the grid N in {GRID_HORIZONS} x limits {GRID_LIMITS} N*m "
        f"(default {GRID_COUNT}; 0 skips the grid)",
    )
    parser.add_argument(
        "--grid-reference", type=int, default=0, help="states per grid cell also solved by the reference (slow)"
    )
    parser.add_argument("--grid-only", action="store_true", help="only the grid, not the state sets")
    parser.add_argument("--markdown", action="store_true", help="print the Markdown table(s) at the end")
    args = parser.parse_args(argv)
    import logging

    from acrobot_drake.design import design_for
    from acrobot_drake.scenario import Scenario

    logging.getLogger("drake").setLevel(logging.WARNING)  # Clarabel's InsufficientProgress, once per state
    design = design_for(Scenario())
    if args.grid_only:
        g = grid(design=design, count=args.grid_count, seed=args.seed, reference_states=args.grid_reference)
        print(
            f"grid: {g['solves']} solves, {g['fallbacks']} fallbacks, {g['uncertified']} uncertified, "
            f"CPU max {g['cpu_max_ms']:.2f} ms"
        )
        if args.markdown:
            print(format_grid_markdown(g))
        return 0
    report = run(
        design=design,
        horizon=args.horizon,
        count=args.count,
        seed=args.seed,
        peers=not args.no_peers,
        duration=args.duration,
        peer_states=args.peer_states,
        grid_count=args.grid_count,
        grid_reference=args.grid_reference,
    )
    if args.markdown:
        print(format_markdown(report))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
