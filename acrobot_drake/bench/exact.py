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
    log=print,
) -> dict:
    """Every state set's line for the exact solver and (``peers``) its peers on a subsample.

    Args:
        design: the linear model and weights (its torque limit is replaced per set).
        horizon: N. count: states per random set. seed: of the random sets and the pushes.
        duration: s, of each closed loop. peer_states: states per set for the peers (every k-th).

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
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--horizon", type=int, default=200)
    parser.add_argument("--count", type=int, default=100, help="states per random set")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=5.0, help="closed-loop length, s")
    parser.add_argument("--no-peers", action="store_true")
    parser.add_argument("--peer-states", type=int, default=50, help="states per set for the peers (a subsample)")
    args = parser.parse_args(argv)
    from acrobot_drake.design import design_for
    from acrobot_drake.scenario import Scenario

    run(
        design=design_for(Scenario()),
        horizon=args.horizon,
        count=args.count,
        seed=args.seed,
        peers=not args.no_peers,
        duration=args.duration,
        peer_states=args.peer_states,
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
