"""Time the exact MPC (:mod:`acrobot_drake.qp.exact`) and its peers per state set:
``python -m acrobot_drake.bench.exact``.

For every state set of :mod:`acrobot_drake.bench.state_sets` (closed loops at 2.5, 3 and 4 N*m and a pushed
closed loop solved warm, in order; random boxes around upright, fallen and spinning states solved cold) prints
one line: median / p99 / max CPU time (``time.process_time``) and wall time per solve in ms, fallbacks, and the
max |u_0 - u_ref| in N*m against the reference solve (:class:`acrobot_drake.mpc.ReferenceMpcProblem`), over the
states where the reference was polished and certified (the others are counted). Then the peers, cold, on the same
condensed pre-stabilised QP: DAQP, PIQP and ProxQP (whichever are installed).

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
    """The solver for a project ``Design`` (its arrays) under a torque limit."""
    return ExactMpcQp(
        Ad=design.model.Ad,
        Bd=design.model.Bd,
        Q=design.Q,
        R=design.R,
        K=design.K,
        S=design.S,
        torque_limit=torque_limit,
        horizon=horizon,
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


def time_exact(qp: ExactMpcQp, states: np.ndarray, warm: bool, u_ref: np.ndarray) -> dict:
    """Solves every state (warm along the sequence if ``warm``), timed per solve."""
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
    return {
        **_stats(cpu, wall),
        "fallbacks": fallbacks,
        "max_error_Nm": float(err.max()) if err.size else None,
        "compared": int(ok.sum()),
        "max_iterations": int(max(iterations)),
        "methods": methods,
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


def available_peers() -> list[type]:
    peers = []
    for cls, module in ((DaqpPeer, "daqp"), (PiqpPeer, "piqp"), (ProxqpPeer, "proxsuite")):
        try:
            __import__(module)
        except ImportError:
            continue
        peers.append(cls)
    return peers


def time_peer(peer: _CondensedPeer, states: np.ndarray, u_ref: np.ndarray) -> dict:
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
    return {**_stats(cpu, wall), "fallbacks": failures, "max_error_Nm": float(err.max()) if err.size else None}


def _line(name: str, r: dict, width: int) -> str:
    err = "-" if r["max_error_Nm"] is None else f"{r['max_error_Nm']:.1e}"
    return (
        f"{name:<{width}} cpu {r['cpu_median_ms']:7.3f} {r['cpu_p99_ms']:7.3f} {r['cpu_max_ms']:7.3f} | "
        f"wall {r['wall_median_ms']:7.3f} {r['wall_p99_ms']:7.3f} {r['wall_max_ms']:7.3f} | "
        f"fallbacks {r['fallbacks']:3d} | max err {err}"
    )


def run(*, horizon: int, count: int, seed: int, peers: bool, duration: float, peer_states: int, log=print) -> dict:
    from acrobot_drake.design import design_for
    from acrobot_drake.scenario import Scenario

    design = design_for(Scenario())
    rng = np.random.default_rng(seed)
    log(f"N = {horizon}; ms per solve as median p99 max; max err = max |u0 - u_ref| N*m over certified references")
    sets = state_sets(rng, count, duration)
    width = max(len(s[0]) for s in sets) + 2
    report = {"horizon": horizon, "sets": []}
    for name, limit, warm, states in sets:
        qp = exact_qp_for(design, horizon, limit)
        qp.solve(states[0])  # compile (numba caches to disk) outside the timing
        u_ref = reference_first_inputs(design, horizon, limit, states)
        r = time_exact(qp, states, warm, u_ref)
        r.update(name=name, limit_Nm=limit, states=len(states), reference_uncertified=int(np.sum(~np.isfinite(u_ref))))
        log(_line(name, r, width) + f" | {r['compared']}/{len(states)} compared | methods {r['methods']}")
        if peers:
            r["peers"] = []
            sub = states[:: max(1, len(states) // peer_states)]
            sub_ref = u_ref[:: max(1, len(states) // peer_states)]
            for cls in available_peers():
                p = time_peer(cls(qp), sub, sub_ref)
                p["name"] = cls.name
                r["peers"].append(p)
                log("  " + _line(cls.name, p, width - 2) + f" | {len(sub)} states")
        report["sets"].append(r)
    return report


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--horizon", type=int, default=200)
    parser.add_argument("--count", type=int, default=100, help="states per random set")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--duration", type=float, default=5.0, help="closed-loop length, s")
    parser.add_argument("--no-peers", action="store_true")
    parser.add_argument("--peer-states", type=int, default=50, help="states per set for the peers (a subsample)")
    args = parser.parse_args(argv)
    run(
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
