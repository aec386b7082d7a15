"""The exact MPC (acrobot_drake.qp.exact) refereed in 100 digits (acrobot_drake.qp.referee), seeded.

    python analysis/exact_referee.py cases      # the N = 800, 3 N*m states of the Limits section
    python analysis/exact_referee.py sweep      # every answer along unrelated sequences, refereed
    python analysis/exact_referee.py loop25     # the 2.5 N*m closed loop: exact, reference, referee
    python analysis/exact_referee.py crosscheck # warm vs cold in double only, seeds 100-159, timed

``cases``: the states where the earlier solver (before the provisional-certificate rule) returned different plans
warm and cold: sequence ``seed`` of :func:`sequence`, state ``index``, solved warm along the sequence and cold.
``sweep``: N = 800 and 400 at 3, 1 and 10 N*m, seeds 2 and 3, every answer with a held step refereed.
``crosscheck``: N = 800 and 400 at 3, 1 and 10 N*m, seeds 100-159 of :func:`sequence` (composition 2), each
state solved warm along the sequence and cold: working sets that differ, fallbacks, solves over 2 ms CPU.
``loop25``: the states of the 2.5 N*m closed loop (bench.state_sets) where the reference's polished u_0 differs
from this solver's by more than 1e-7 N*m, with the referee's verdict on both working sets.
"""

import dataclasses

import mpmath
import numpy as np

from acrobot_drake.bench.state_sets import box_states, closed_loop_states, fallen_states, spinning_states
from acrobot_drake.design import design_for
from acrobot_drake.qp import MpcProblem, ReferenceMpcProblem
from acrobot_drake.qp.exact import ExactMpcQp
from acrobot_drake.qp.referee import Referee
from acrobot_drake.scenario import Scenario

#: (composition, seed, index): the warm/cold disagreements of the earlier solver at N = 800, 3 N*m.
CASES = [(0, 2, 11), (1, 21, 8), (1, 31, 1), (1, 34, 12)]


def sequence(seed: int, composition: int) -> np.ndarray:
    """Unrelated states (boxes x1, x10, x3 around upright, fallen; 1: more x10 boxes; 2: also spinning)."""
    rng = np.random.default_rng(seed)
    parts = [box_states(rng, 4, 1), box_states(rng, 4 if composition == 0 else 6, 10), box_states(rng, 4, 3)]
    parts.append(fallen_states(rng, 2))
    if composition == 2:
        parts.append(spinning_states(rng, 2))
    return np.vstack(parts)


def runs(W) -> list[tuple[int, int, int]]:
    """(sign, first step, length) per run of a working set."""
    out, k = [], 0
    while k < len(W):
        j = k
        while j < len(W) and W[j] == W[k]:
            j += 1
        out.append((int(W[k]), k, j - k))
        k = j
    return out


def tools(design, horizon, limit):
    """The exact solver and the referee, both reading the QP from one MathematicalProgram at this limit."""
    limited = dataclasses.replace(design, torque_limit=limit)
    problem = MpcProblem(design=limited, horizon=horizon)
    return ExactMpcQp.from_program(problem), Referee.from_program(problem), limited


def cases(design) -> None:
    qp, referee, _ = tools(design, 800, 3.0)
    for composition, seed, index in CASES:
        states = sequence(seed, composition)
        working = None
        for x in states[: index + 1]:
            U_warm, working, info_warm = qp.solve(x, working)
        U_cold, W_cold, info_cold = qp.solve(x)
        print(f"seed {seed} state {index}: x0 = {x.tolist()!r}")
        for name, U, W, info in (("warm", U_warm, working, info_warm), ("cold", U_cold, W_cold, info_cold)):
            v = referee.check(x, W)
            print(f"  {name}: {info.method}, double dual {info.dual:.2g}, runs {runs(W)}")
            print(
                f"    referee: certified {v.certified}, min multiplier {float(v.min_multiplier):.3g}, cost "
                f"{mpmath.nstr(v.cost, 10)}, digits agreeing at 100/200: {v.agreement:.0f}, |u0 - referee| "
                f"{abs(U[0] - v.U[0]):.2g}"
            )


def sweep(design) -> None:
    total = wrong = differ = provisional = 0
    for horizon in (800, 400):
        for limit in (3.0, 1.0, 10.0):
            qp, referee, _ = tools(design, horizon, limit)
            for seed in (2, 3):
                working = None
                for x in sequence(seed, 2):
                    U_warm, working, info_warm = qp.solve(x, working)
                    U_cold, W_cold, info_cold = qp.solve(x)
                    provisional += ("lowest" in info_warm.status) + ("lowest" in info_cold.status)
                    same = np.array_equal(working, W_cold)
                    differ += not same
                    answers = [(W_cold, U_cold, info_cold)] + ([] if same else [(working, U_warm, info_warm)])
                    for W, U, info in answers:
                        if info.fallback or not np.any(W != 0):
                            wrong += info.fallback
                            continue  # a fallback (counted), or the LQR plan (no held step: nothing to decide)
                        v = referee.check(x, W, cross_check=False)
                        total += 1
                        if not v.certified or abs(v.U[0] - U[0]) > 1e-9:
                            wrong += 1
                            print("  not the referee's optimum:", horizon, limit, seed, x.tolist(), info.method)
            print(
                f"N {horizon} {limit:g} N*m: refereed {total}, wrong or fallback {wrong}, warm/cold working sets "
                f"differ {differ}, answers chosen by cost among provisional certificates {provisional} (cumulative)"
            )


def loop25(design) -> None:
    qp, referee, limited = tools(design, 200, 2.5)
    reference = ReferenceMpcProblem(design=limited, horizon=200)
    working = None
    for i, x in enumerate(closed_loop_states(2.5, 5.0)):
        U, working, _ = qp.solve(x, working)
        if np.abs(U).max() < 2.5 - 1e-9:
            continue  # no held step: nothing for the polish to get wrong
        U_ref = reference.solve(x)
        if U_ref is None or not reference.last_polished or abs(U_ref[0] - U[0]) <= 1e-7:
            continue
        W_ref = np.where(np.abs(U_ref) >= 2.5 - 1e-9, np.sign(U_ref), 0).astype(np.int8)
        v = referee.check(x, working)
        print(
            f"state {i} (t = {i * 0.01:.2f} s): |u0 - u0_ref| {abs(U_ref[0] - U[0]):.3g}; same working set "
            f"{np.array_equal(W_ref, working)}; referee certified {v.certified} (digits agreeing {v.agreement:.0f}); "
            f"|exact - referee| {abs(U[0] - v.U[0]):.2g}, |reference - referee| {abs(U_ref[0] - v.U[0]):.3g}; "
            f"cost: referee {mpmath.nstr(v.cost, 15)}, exact's plan {qp.cost(x, U)!r}, "
            f"reference's {qp.cost(x, U_ref)!r}"
        )


def crosscheck(design) -> None:
    import time

    cpu, solves, differ, fallbacks, by_cost = [], 0, 0, 0, 0
    for horizon in (800, 400):
        for limit in (3.0, 1.0, 10.0):
            qp, _, _ = tools(design, horizon, limit)
            for seed in range(100, 160):
                working = None
                for i, x in enumerate(sequence(seed, 2)):
                    t = time.process_time()
                    U_warm, working, info_warm = qp.solve(x, working)
                    cpu.append(time.process_time() - t)
                    t = time.process_time()
                    U_cold, W_cold, info_cold = qp.solve(x)
                    cpu.append(time.process_time() - t)
                    solves += 2
                    by_cost += ("lowest" in info_warm.status) + ("lowest" in info_cold.status)
                    fallbacks += info_warm.fallback + info_cold.fallback
                    if not info_warm.fallback and not info_cold.fallback and not np.array_equal(working, W_cold):
                        differ += 1
                        print("  warm and cold differ:", horizon, limit, seed, i, x.tolist())
                    for name, info, ms in (("warm", info_warm, cpu[-2]), ("cold", info_cold, cpu[-1])):
                        if ms > 2e-3:
                            print(
                                f"  over 2 ms: N {horizon} {limit:g} N*m seed {seed} state {i} {name}: "
                                f"{ms * 1e3:.2f} ms, "
                                f"{info.method}, {info.iterations} working sets"
                            )
    ms = np.array(cpu) * 1e3
    print(
        f"{solves} solves: {differ} states with warm != cold, {fallbacks} fallbacks, {by_cost} chosen by cost; CPU "
        f"median {np.median(ms):.3f}, p99 {np.percentile(ms, 99):.3f}, max {ms.max():.3f} ms"
    )


if __name__ == "__main__":
    import argparse

    commands = {"cases": cases, "sweep": sweep, "loop25": loop25, "crosscheck": crosscheck}
    parser = argparse.ArgumentParser(
        prog="python analysis/exact_referee.py",
        description=__doc__.split("\n\n")[0],
        epilog=__doc__.split("\n\n", 2)[2],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument(
        "what", nargs="?", default="cases", choices=sorted(commands), help="which check (default cases)"
    )
    commands[parser.parse_args().what](design_for(Scenario()))
