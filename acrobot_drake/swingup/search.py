"""A plain simulation of swing-up with hand-off, and the gain search that picked the shipped gains.

``python -m acrobot_drake.swingup.search`` draws random gain sets (seeded), screens
them at 5 N*m on a few perturbed hanging starts, and prints the best ones' share of
20 seeded perturbed starts that swing up and balance within 30 s, their entry
times into the certified set and peak |u| (``--holdout 100``: also on 100 other
starts). The simulation is a plain-float fixed-step RK4 of the closed-form model
(:mod:`acrobot_drake.swingup.energy`), the torque held for each control period dt,
so it is fast enough for a search; the project's Drake closed loop confirms the
result (``python -m acrobot_drake.swingup.montecarlo``, tests/test_swingup_law.py).
The random search draws main's five gains (k_e, k_s, a_max, k_p, k_d); the top
stiffness, the capture and the energy adaptation stay at their shipped values
(chosen by the measurements in docs/swingup.md). ``plant_model`` of
:func:`simulate_swingup` simulates a plant other than the law's model (model error).

Hand-off: at each sample t_k the (wrapped) state is tested against the
certified set {x^T P x <= rho} (:mod:`acrobot_drake.roa`); inside it the clipped
LQR u = clip(-K x) takes over; before, the swing-up policy runs
(:class:`~acrobot_drake.swingup.law.SwingUpPolicy`: the law, its adapted energy target
and the capture, as the ``swingup`` controller kind). It hands back to the swing-up law only if the
state leaves the larger set {x^T P x <= exit_factor * rho} (hysteresis, so a
sampled-data step just across the boundary does not chatter).

Why hand-off takes long: the certified set of the project's LQR is thin (its
thinnest semi-axis is 0.004 in S's stiffest direction). Along the rigid
pendulum's orbit into the upright (q2 = q2dot = 0), min x^T S x / rho is 0.73 for
an energy error of 0.01 J and 1.9 for 0.03 J, and 0.84 for a q2 offset of 0.01
rad at E~ = 0 (measured): the swing-up must bring E~ to ~0.01 J of 49 J and the
links to ~0.01 rad of alignment before the set catches it.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import sys
import time

import numpy as np

from acrobot_drake.swingup.energy import AcrobotModel
from acrobot_drake.swingup.law import SpongSwingUp, SwingUpGains, SwingUpPolicy, TopEnergyAdapter

#: Balanced: |q1|, |q2| (wrapped) <= this, rad, over the last BALANCE_WINDOW_S of the run (as acrobot_drake.metrics).
BALANCE_BAND_RAD = 0.1
BALANCE_WINDOW_S = 1.0


def wrap_state(x: np.ndarray) -> np.ndarray:
    """Public state with q1, q2 wrapped to [-pi, pi]."""
    out = np.array(x, dtype=float)
    for i in (0, 2):
        out[i] -= 2.0 * math.pi * round(out[i] / (2.0 * math.pi))
    return out


@dataclasses.dataclass(frozen=True)
class HandOff:
    """The balancing controller and its certified set (plain arrays).

    Attributes:
        K: (4,) LQR gain, public order, u = -K x (N*m per unit state).
        P: (4, 4) the certificate's quadratic form. rho: its level (x^T P x <= rho is the set).
        torque_limit: N*m. exit_factor: hand back to swing-up beyond x^T P x > exit_factor * rho.
    """

    K: np.ndarray
    P: np.ndarray
    rho: float
    torque_limit: float
    exit_factor: float = 4.0

    def level(self, x_wrapped: np.ndarray) -> float:
        return float(x_wrapped @ self.P @ x_wrapped)


@dataclasses.dataclass
class SwingUpRun:
    """Outcome of one plain simulation.

    Attributes:
        entry_time: first t_k (s) at which the state was inside the certified set, or None.
        peak_abs_u: max |u| applied, N*m.
        balanced: |q| <= BALANCE_BAND_RAD over the last BALANCE_WINDOW_S and in balance mode at the end.
        handoffs: number of switches swing-up -> balance.
        t, x, u, mode: the sampled trajectory (K,), (K, 4), (K,), (K,) (mode 1 = balance), if recorded.
    """

    entry_time: float | None
    peak_abs_u: float
    balanced: bool
    handoffs: int
    t: np.ndarray | None = None
    x: np.ndarray | None = None
    u: np.ndarray | None = None
    mode: np.ndarray | None = None


def _rk4_held(model: AcrobotModel, x: tuple, u: float, dt: float, substeps: int) -> tuple:
    h = dt / substeps
    f = model.derivative
    for _ in range(substeps):
        k1 = f(x, u)
        x2 = tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k1, strict=True))
        k2 = f(x2, u)
        x3 = tuple(xi + 0.5 * h * ki for xi, ki in zip(x, k2, strict=True))
        k3 = f(x3, u)
        x4 = tuple(xi + h * ki for xi, ki in zip(x, k3, strict=True))
        k4 = f(x4, u)
        x = tuple(xi + h / 6.0 * (a + 2.0 * b + 2.0 * c + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True))
    return x


def simulate_swingup(
    *,
    law: SpongSwingUp,
    handoff: HandOff,
    x0,
    duration: float = 30.0,
    dt: float = 0.01,
    substeps: int = 4,
    record: bool = False,
    stop_when_settled: bool = True,
    capture_factor: float | None = None,
    adapter: TopEnergyAdapter | None = None,
    plant_model: AcrobotModel | None = None,
) -> SwingUpRun:
    """Swing-up policy until the certified set, then clipped LQR; plain RK4, u held on [t_k, t_k + dt).

    Args:
        law: the swing-up law (its torque limit is applied to its output).
        handoff: the balancing controller and its set (its torque limit clips the LQR).
        x0: (4,) public initial state. duration: s. dt: control period, s. substeps: RK4 steps per period.
        stop_when_settled: end early once in balance mode with x^T P x <= 1e-6 * rho (then it stays
            balanced: the set is invariant and the state has converged); the outcome is unchanged.
        capture_factor, adapter: the swing-up mode's capture and energy adaptation
            (:class:`~acrobot_drake.swingup.law.SwingUpPolicy`; default the shipped ones).
        plant_model: the simulated acrobot (default the law's model; another one is a model error).
    """
    num_steps = int(round(duration / dt))
    window = int(round(BALANCE_WINDOW_S / dt))
    x = tuple(float(v) for v in x0)
    K = np.asarray(handoff.K, dtype=float).ravel()
    limit = handoff.torque_limit
    policy = SwingUpPolicy(
        law=law,
        adapter=adapter if adapter is not None else TopEnergyAdapter(model=law.model, **SHIPPED_ADAPTER),
        K=K,
        P=np.asarray(handoff.P, dtype=float),
        rho=handoff.rho,
        capture_factor=SHIPPED_CAPTURE_FACTOR if capture_factor is None else capture_factor,
    )
    plant = law.model if plant_model is None else plant_model
    memory = policy.adapter.initial()
    mode = 0
    entry, peak, handoffs = None, 0.0, 0
    ts, xs, us, ms = [], [], [], []
    recent_ok = []
    for k in range(num_steps):
        xw = wrap_state(np.array(x))
        level = handoff.level(xw)
        if mode == 0 and level <= handoff.rho:
            mode, handoffs = 1, handoffs + 1
            if entry is None:
                entry = k * dt
        elif mode == 1 and level > handoff.exit_factor * handoff.rho:
            mode = 0
        if mode == 1:
            memory = policy.adapter.step(memory, xw)
            u = float(np.clip(-K @ xw, -limit, limit))
        else:
            u, memory, _ = policy.step(xw, memory)
        peak = max(peak, abs(u))
        if record:
            ts.append(k * dt)
            xs.append(xw)
            us.append(u)
            ms.append(mode)
        recent_ok.append(mode == 1 and abs(xw[0]) <= BALANCE_BAND_RAD and abs(xw[2]) <= BALANCE_BAND_RAD)
        if stop_when_settled and not record and mode == 1 and level <= 1e-6 * handoff.rho:
            return SwingUpRun(entry_time=entry, peak_abs_u=peak, balanced=True, handoffs=handoffs)
        x = _rk4_held(plant, x, u, dt, substeps)
        if not all(math.isfinite(v) and abs(v) < 1e6 for v in x):
            break
    xw = wrap_state(np.array(x))
    ok_end = mode == 1 and abs(xw[0]) <= BALANCE_BAND_RAD and abs(xw[2]) <= BALANCE_BAND_RAD
    balanced = bool(ok_end and len(recent_ok) >= window and all(recent_ok[-window:]))
    run = SwingUpRun(entry_time=entry, peak_abs_u=peak, balanced=balanced, handoffs=handoffs)
    if record:
        run.t, run.x, run.u, run.mode = np.array(ts), np.array(xs), np.array(us), np.array(ms)
    return run


#: Perturbations of the hanging state: x0 = [pi, 0, 0, 0] + N(0, PERTURBATION_STD^2) per coordinate (rad, rad/s).
PERTURBATION_STD = 0.05
#: The seed of the perturbed starts every report uses.
STARTS_SEED = 2026


def perturbed_starts(count: int, *, seed: int = STARTS_SEED, std: float = PERTURBATION_STD) -> np.ndarray:
    """``count`` seeded starts near hanging, (count, 4): [pi, 0, 0, 0] + N(0, std^2) per coordinate."""
    rng = np.random.default_rng(seed)
    return np.array([math.pi, 0.0, 0.0, 0.0]) + rng.normal(scale=std, size=(count, 4))


#: The shipped gains at 5 N*m: the search's finalists (``python -m acrobot_drake.swingup.search --holdout 100``,
#: printed to 3 significant digits) ranked by their share of 100 held-out starts (seed 7): 94 of 100 balanced
#: within 30 s in the plain simulation, entry median 18.7 s. The search's ranking on 20 starts is noisy: the
#: swing is chaotic, so rounding a gain to 3 digits moved a set from 19/20 to 17/20.
SHIPPED_GAINS = SwingUpGains(
    energy_gain=1.14,
    energy_sine_gain=15.0,
    energy_sine_limit=math.inf,
    kp=3.77,
    kd=8.64,
    top_kp=50.0,
    top_power=16.0,
    torque_limit=5.0,
)
#: The shipped capture: the clipped LQR below 30 x the certified level (not proven; it steers into the set).
SHIPPED_CAPTURE_FACTOR = 30.0
#: The shipped energy adaptation (TopEnergyAdapter's fields but the model).
SHIPPED_ADAPTER = {"gain": 0.5, "energy_gate": 1.5, "q2_gate": 0.1, "limit": 5.0}


def evaluate(law: SpongSwingUp, handoff: HandOff, starts: np.ndarray, *, duration: float = 30.0) -> list[SwingUpRun]:
    """One plain run per start."""
    return [simulate_swingup(law=law, handoff=handoff, x0=x0, duration=duration) for x0 in starts]


def _random_gains(rng: np.random.Generator, limit: float) -> SwingUpGains:
    # Parametrised by what sets the behaviour: in the aligned regime the elbow's speed follows a_e / k_d, so
    # dE~/dt ~ -2.45 (k_s / k_d) E~ sin^2 q1: the ratio k_s / k_d is the energy regulation's rate.
    kd = float(10 ** rng.uniform(0, 1))
    return SwingUpGains(
        energy_gain=float(10 ** rng.uniform(-0.5, 0.5)),
        energy_sine_gain=kd * float(10 ** rng.uniform(0, 1)),
        energy_sine_limit=float(10 ** rng.uniform(0, 1.3)) if rng.uniform() < 0.7 else math.inf,
        kp=float(10 ** rng.uniform(-0.3, 1)),
        kd=kd,
        torque_limit=limit,
    )


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--torque-limit", type=float, default=5.0, help="N*m (default 5)")
    parser.add_argument("--duration", type=float, default=30.0, help="s (default 30)")
    parser.add_argument("--samples", type=int, default=150, help="random gain sets to try (default 150)")
    parser.add_argument("--seed", type=int, default=5, help="seed of the random gain sets (default 5)")
    parser.add_argument("--screen", type=int, default=4, help="perturbed starts in the first screen (default 4)")
    parser.add_argument("--starts", type=int, default=20, help="perturbed starts for the finalists (default 20)")
    parser.add_argument("--finalists", type=int, default=8, help="gain sets evaluated on all starts (default 8)")
    parser.add_argument(
        "--holdout", type=int, default=0, help="also run each finalist on this many held-out starts (seed 7)"
    )
    parser.add_argument("--shipped-only", action="store_true", help="evaluate only SHIPPED_GAINS on --starts starts")
    args = parser.parse_args(argv)
    from acrobot_drake.design import design_for
    from acrobot_drake.roa import certify
    from acrobot_drake.scenario import Scenario
    from acrobot_drake.swingup.energy import model_from_urdf

    scenario = Scenario(torque_limit=args.torque_limit)
    design = design_for(scenario)
    cert = certify(scenario)
    handoff = HandOff(K=design.K[0], P=cert.P_array, rho=cert.rho, torque_limit=args.torque_limit)
    model = model_from_urdf()
    start, cpu = time.perf_counter(), time.process_time()
    starts = perturbed_starts(args.starts)
    if args.shipped_only:
        finalists = [dataclasses.replace(SHIPPED_GAINS, torque_limit=args.torque_limit)]
    else:
        rng = np.random.default_rng(args.seed)
        screen = perturbed_starts(args.screen, seed=STARTS_SEED + 1)
        scored = []
        for _ in range(args.samples):
            gains = _random_gains(rng, args.torque_limit)
            runs = evaluate(SpongSwingUp(model=model, gains=gains), handoff, screen, duration=args.duration)
            ok = [r for r in runs if r.balanced]
            if ok:
                scored.append((-len(ok), float(np.median([r.entry_time for r in ok])), gains))
        scored.sort(key=lambda item: item[:2])
        finalists = [gains for *_, gains in scored[: args.finalists]]
    print(
        f"certified set x'Sx <= {cert.rho:.4g} (limit level {cert.rho_limit:.4g}); "
        f"{args.starts} starts [pi, 0, 0, 0] + N(0, {PERTURBATION_STD}^2), seed {STARTS_SEED}"
    )
    holdout = perturbed_starts(args.holdout, seed=7) if args.holdout else None
    print("energy_gain energy_sine_gain energy_sine_limit kp kd | balanced | entry median / max s | peak |u| [| held]")
    for gains in finalists:
        runs = evaluate(SpongSwingUp(model=model, gains=gains), handoff, starts, duration=args.duration)
        ok = [r for r in runs if r.balanced]
        entries = [r.entry_time for r in ok]
        median = f"{np.median(entries):.2f} / {max(entries):.2f}" if entries else "- / -"
        print(
            f"{gains.energy_gain:.3g} {gains.energy_sine_gain:.3g} {gains.energy_sine_limit:.3g} {gains.kp:.3g} "
            f"{gains.kd:.3g} | {len(ok)}/{len(runs)} | {median} | {max(r.peak_abs_u for r in runs):.2f}",
            end="",
        )
        if holdout is not None:
            held = evaluate(SpongSwingUp(model=model, gains=gains), handoff, holdout, duration=args.duration)
            held_ok = [r.entry_time for r in held if r.balanced]
            held_median = f", entry median {np.median(held_ok):.2f} s" if held_ok else ""
            print(f" | {len(held_ok)}/{len(held)}{held_median}", end="")
        print()
    print(f"{time.perf_counter() - start:.1f} s wall, {time.process_time() - cpu:.1f} s CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
