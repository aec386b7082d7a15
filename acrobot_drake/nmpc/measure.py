"""Measures the RTI NMPC in a plain closed loop on the RK4 model (no Drake diagram).

    python -m acrobot_drake.nmpc.measure [--x0 Q1 Q1DOT Q2 Q2DOT ...] [--torque-limit NM]
        [--duration S] [--rays] [--python-recursions] [--horizon N] [--h S] [--r-scale X]
        [--terminal-scale X] [--sqp-iterations K]

For each x0: CPU time per control step (``time.process_time``, and wall time), median / p90 /
p99 / max, the median of each phase, QP iterations, resets, and whether it balances
(|x(T)| < 1e-3 and |q1| never beyond 1.5 rad), next to clipped LQR (the dt = 0.01 s ZOH
design with the same Q, R) on the same plant. ``--rays`` bisects the balancing radius along
a few state directions for both. The plant is the RK4 model with 10 substeps per dt.
"""

from __future__ import annotations

import argparse
import platform
import sys
import time

import numpy as np
from scipy.linalg import solve_discrete_are

from acrobot_drake.linearization import discretize, linearize_upright
from acrobot_drake.nmpc import rti
from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.nmpc.rti import RtiNmpc

Q = np.diag([10.0, 1.0, 10.0, 1.0])
R = 1.0
DT = 0.01
SUBSTEPS = 10


def clipped_lqr_gain() -> np.ndarray:
    """The project's LQR gain: ZOH model at dt, weights Q, R, u = -K x."""
    A, B = linearize_upright()
    Ad, Bd = discretize(A, B, DT)
    S = solve_discrete_are(Ad, Bd, Q, R * np.eye(1))
    return np.linalg.solve(R + Bd.T @ S @ Bd, Bd.T @ S @ Ad)[0]


def rollout(model, controller, x0, steps, limit, K):
    """Closed loop; controller is an RtiNmpc or "lqr". Returns (balanced, final x, infos)."""
    x, memory, infos, upright = np.array(x0, dtype=float), None, [], True
    for _ in range(steps):
        if controller == "lqr":
            u = float(np.clip(-K @ x, -limit, limit))
        else:
            u, memory, info = controller.step(x, memory)
            infos.append(info)
        for _ in range(SUBSTEPS):
            x = model.rk4_step(x, u, DT / SUBSTEPS)
        upright = upright and abs(x[0]) <= 1.5
    return bool(upright and np.linalg.norm(x) < 1e-3), x, infos


def radius(model, controller, direction, limit, K, steps, hi, bisections=7):
    """Largest s (to hi / 2^bisections) with s * direction balancing."""
    lo = 0.0
    for _ in range(bisections):
        mid = 0.5 * (lo + hi)
        if rollout(model, controller, mid * np.asarray(direction, dtype=float), steps, limit, K)[0]:
            lo = mid
        else:
            hi = mid
    return lo, hi


def _percentiles(values_s):
    v = 1e3 * np.asarray(values_s)
    return "median {:.3f}  p90 {:.3f}  p99 {:.3f}  max {:.3f} ms".format(*np.percentile(v, [50, 90, 99, 100]))


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--x0", type=float, nargs="+", default=[0.03, 0, 0, 0, 0.026, 0, 0, 0])
    parser.add_argument("--torque-limit", type=float, default=3.0)
    parser.add_argument("--duration", type=float, default=5.0)
    parser.add_argument("--terminal-scale", type=float, default=1.0)
    parser.add_argument("--horizon", type=int, default=50, help="N, shooting intervals")
    parser.add_argument("--h", type=float, default=0.02, help="s, every interval after the first")
    parser.add_argument("--r-scale", type=float, default=1.0, help="the NMPC plans with R times this")
    parser.add_argument("--sqp-iterations", type=int, default=1, help="SQP iterations per control step")
    parser.add_argument("--rays", action="store_true")
    parser.add_argument("--python-recursions", action="store_true", help="time without numba")
    args = parser.parse_args(argv)
    if len(args.x0) % 4:
        parser.error("--x0 takes 4 numbers per state")
    if args.python_recursions:
        rti._riccati, rti._forward = rti._riccati_py, rti._forward_py
    model = AcrobotModel.from_plant()
    limit = args.torque_limit
    nmpc = RtiNmpc(
        model=model,
        Q=Q,
        R=args.r_scale * R,
        torque_limit=limit,
        dt=DT,
        h=args.h,
        horizon=args.horizon,
        terminal_scale=args.terminal_scale,
        sqp_iterations=args.sqp_iterations,
    )
    K = clipped_lqr_gain()
    steps = int(round(args.duration / DT))
    compiled = rti.COMPILED and not args.python_recursions
    print(f"# {platform.processor() or platform.machine()}, Python {sys.version.split()[0]}, numpy {np.__version__}")
    print(
        f"# N = {nmpc.N}, h = {nmpc.h} s, dt = {DT} s, |u| <= {limit} N*m, R x {args.r_scale:g}, terminal x "
        f"{args.terminal_scale:g}, {nmpc.sqp_iterations} SQP iteration(s) per step, recursions compiled: {compiled}"
    )
    all_cpu = []
    for x0 in np.reshape(args.x0, (-1, 4)):
        lqr_ok, lqr_x, _ = rollout(model, "lqr", x0, steps, limit, K)
        wall0 = time.perf_counter()
        ok, x_end, infos = rollout(model, nmpc, x0, steps, limit, K)
        wall = time.perf_counter() - wall0
        cpu = [i["cpu_time"] for i in infos]
        all_cpu += cpu
        print(f"\nx0 = {[float(v) for v in x0]}: NMPC balances: {ok} (x(T) = {np.round(x_end, 4)})")
        print(f"  clipped LQR balances: {lqr_ok}")
        print(f"  CPU per step  {_percentiles(cpu)}   ({len(cpu)} steps, loop wall {wall:.2f} s incl. plant)")
        print(f"  wall per step {_percentiles([i['times']['total'] for i in infos])}")
        phases = {}
        for info in infos:
            for name, value in info.get("times", {}).items():
                phases.setdefault(name, []).append(value)
        print("  median wall per phase: " + ", ".join(f"{n} {1e6 * np.median(v):.0f} us" for n, v in phases.items()))
        iterations = [i.get("qp_iterations", 0) for i in infos]
        resets = [k for k, i in enumerate(infos) if i["reset"]]
        polished = sum(bool(i.get("polished")) for i in infos)
        print(
            f"  QP iterations median {np.median(iterations):.0f}, max {max(iterations)}; resets {len(resets)}"
            f" (first at step {resets[0] if resets else '-'}); polished {polished}; "
            f"fallbacks {sum(i['fallback'] for i in infos)}"
        )
    print(f"\nall steps: CPU {_percentiles(all_cpu)}")
    if args.rays:
        print("\nbalancing radius along each direction (bisection, 7 halvings):")
        for direction, hi in (([1, 0, 0, 0], 0.1), ([0, 1, 0, 0], 0.2), ([0, 0, 1, 0], 0.1), ([0, 0, 0, 1], 0.2)):
            r_lqr = radius(model, "lqr", direction, limit, K, steps, hi)
            r_nmpc = radius(model, nmpc, direction, limit, K, steps, hi)
            print(
                f"  {direction}: clipped LQR [{r_lqr[0]:.4f}, {r_lqr[1]:.4f}), NMPC [{r_nmpc[0]:.4f}, {r_nmpc[1]:.4f})"
                f"  ratio {r_nmpc[0] / r_lqr[0]:.2f}"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
