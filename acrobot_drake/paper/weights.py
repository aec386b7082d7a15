"""Why mpc_paper uses W = 0.01: ``python -m acrobot_drake.paper_weights``.

The paper's unconstrained MPC is a fixed linear gain (one Newton step solves
its quadratic cost), so its closed-loop stability on the discrete linear model
is the spectral radius of Ad - Bd K_mpc. This prints that radius, the slowest
mode's time constant and the first input from the scenario's x0, across input
weights W, next to the LQR's, and the W at which the MPC turns unstable. The
README's table comes from this command.
"""

import math
import sys

import numpy as np

from acrobot_drake.budget import MAX_MEMORY_BYTES, Cost, check_budget
from acrobot_drake.cli import OneLineParser, run_tool
from acrobot_drake.controllers import resolve
from acrobot_drake.controllers.mpc_paper import PaperMpc, memory_bytes, unconstrained_gain
from acrobot_drake.design import design_for
from acrobot_drake.scenario import ScenarioError, load_scenario, validate

#: Input weights swept, 1/(N*m)^2.
WEIGHTS = (1.0, 0.3, 0.1, 0.03, 0.01, 0.003, 0.001)


def _paper_mpc(design, horizon: int, W: float) -> PaperMpc:
    return PaperMpc(design=design, horizon=horizon, W=W, newton_tolerance=1.0, newton_max_iterations=1)


def critical_weight(design, horizon: int, low: float = 1e-4, high: float = 10.0) -> float | None:
    """The W (to 1%) where the paper MPC's spectral radius crosses 1, by bisection
    in log W; None if it does not cross in [low, high]."""
    stable = lambda W: design.spectral_radius(unconstrained_gain(design, horizon=horizon, W=W)) < 1.0  # noqa: E731
    try:
        if stable(high) or not stable(low):
            return None
    except ValueError:  # H numerically singular at this horizon
        return None
    while high / low > 1.01:
        mid = math.sqrt(low * high)
        low, high = (mid, high) if stable(mid) else (low, mid)
    return math.sqrt(low * high)


def report(scenario, horizon: int) -> str:
    design = design_for(scenario)
    dt, x0 = scenario.dt, scenario.x0_array
    lines = [
        f"Paper MPC (C = I, no terminal cost, horizon {horizon}) vs DLQR, Q = diag"
        f"{tuple(float(v) for v in np.diag(design.Q))}, R = {scenario.R:g}, dt = {dt:g} s, "
        f"x0 = {list(scenario.x0)}",
        "",
        "| controller | W (1/(N·m)²) | cond(H) | spectral radius | slowest time constant (s) | u0 at x0 (N·m) |",
        "|---|---|---|---|---|---|",
    ]

    def row(label, W, gain, cond):
        rho = design.spectral_radius(gain)
        tau = -dt / math.log(rho) if rho < 1.0 else math.inf
        tau_text = f"{tau:.2f}" if math.isfinite(tau) else "unstable"
        return f"| {label} | {W} | {cond} | {rho:.4f} | {tau_text} | {-(gain @ x0)[0]:.2f} |"

    lines.append(row("lqr", "-", design.K, "-"))
    for W in WEIGHTS:
        try:
            mpc = _paper_mpc(design, horizon, W)
        except ValueError:
            lines.append(f"| mpc_paper | {W:g} | H not numerically positive definite | - | - | - |")
            continue
        lines.append(row("mpc_paper", f"{W:g}", mpc.linear_gain(), f"{np.linalg.cond(mpc.H):.2g}"))
    W_star = critical_weight(design, horizon)
    lines.append("")
    lines.append(
        f"The paper's MPC is stable for W below about {W_star:.3g}. Rows with cond(H) above ~1e13 "
        "carry few correct digits (double precision)."
        if W_star is not None
        else "No stability boundary was found for W in [1e-4, 10] (or H was singular on the way)."
    )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = OneLineParser(prog="python -m acrobot_drake.paper_weights", description=__doc__.split("\n\n")[1])
    parser.add_argument("--scenario", metavar="FILE", help="scenario YAML or shipped name (default: paper)")
    parser.add_argument("--horizon", type=int, metavar="N", help="horizon in steps (default: the scenario's)")
    parser.add_argument("--force", action="store_true", help="run a horizon beyond the memory limit anyway")
    args = parser.parse_args(argv)
    try:
        scenario = validate(load_scenario(args.scenario))
        horizon = (
            args.horizon if args.horizon is not None else resolve("mpc_paper", scenario.controller_configs)[1].horizon
        )
        if horizon < 1:
            raise ScenarioError(f"--horizon must be >= 1, got {horizon}")
        # Each weight builds the paper MPC's dense matrices once.
        cost = Cost("memory of the paper MPC at --horizon", memory_bytes(horizon), MAX_MEMORY_BYTES, "bytes")
        check_budget([cost], force=args.force, prog=parser.prog)
    except ScenarioError as e:
        print(f"{parser.prog}: error: {e}", file=sys.stderr)
        return 2
    print(report(scenario, horizon))
    return 0


if __name__ == "__main__":
    sys.exit(run_tool(main, prog="python -m acrobot_drake.paper_weights"))
