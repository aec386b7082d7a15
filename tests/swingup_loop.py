"""Swing-up from hanging with hand-off to clipped LQR, in the project's Drake closed loop.

Runs the package's ``swingup`` controller kind (:mod:`acrobot_drake.controllers.swingup`,
target ``lqr``): the swing-up law until the sampled, wrapped state is inside the
SOS-certified set {x^T S x <= rho} (:func:`acrobot_drake.roa.certify`), then the clipped
LQR, back to swing-up only beyond exit_factor * rho; the mode is its logged signal.

    python tests/swingup_loop.py [--starts 20] [--duration 30] [--seed 2026]

(the user's command is ``python -m acrobot_drake.swingup.montecarlo``)

runs ``--starts`` seeded perturbed starts (``acrobot_drake.swingup.starts.perturbed_starts``)
plus the exact hanging state at 5 N*m with the shipped gains, and prints, per run, the
swing-up time (first entry into the certified set), peak |u| and whether it ended balanced
(``acrobot_drake.results.metrics.balanced``). ``python -m acrobot_drake.swingup.montecarlo``
does the same for every instance of a scenario with one built diagram each, and summarises.
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from acrobot_drake.comparison import prepare
from acrobot_drake.controllers.swingup import SwingUpConfig
from acrobot_drake.loop import simulate
from acrobot_drake.results.metrics import balanced
from acrobot_drake.roa import certify
from acrobot_drake.scenario import load_scenario, merge_yaml
from acrobot_drake.swingup import SwingUpGains
from acrobot_drake.swingup.law import SHIPPED_GAINS
from acrobot_drake.swingup.starts import STARTS_SEED, perturbed_starts


class HandOff:
    """The hand-off's clipped LQR and certified set, as plain arrays (an independent check of the controller's).

    Attributes:
        K: (4,) LQR gain, public order (u = -K x, N*m per unit state). P: (4, 4), rho: the certified set
            {x^T P x <= rho}. torque_limit: N*m.
    """

    def __init__(self, *, K, P, rho: float, torque_limit: float):
        self.K, self.P = np.asarray(K, dtype=float), np.asarray(P, dtype=float)
        self.rho, self.torque_limit = float(rho), float(torque_limit)

    def level(self, x: np.ndarray) -> float:
        """x^T P x at a public state (4,), angles wrapped."""
        x = np.array(x, dtype=float)
        for i in (0, 2):
            x[i] -= 2.0 * np.pi * round(x[i] / (2.0 * np.pi))
        return float(x @ self.P @ x)


def modes_of(trajectory, handoff: HandOff | None = None) -> np.ndarray:
    """The controller's logged mode at each step (0 swing-up, 1 balance), as ints."""
    return np.asarray(trajectory.signals["mode"]).astype(int)


def swing_up_scenario(
    x0,
    *,
    duration: float = 30.0,
    torque_limit: float = 5.0,
    gains: SwingUpGains = SHIPPED_GAINS,
    scenario_text: str | None = None,
    **config_fields,
):
    """The shipped swing-up scenario from x0, one instance ``swingup_lqr`` with these gains (top_kp None: kp),
    other SwingUpConfig fields from ``config_fields`` (e.g. capture_factor, adapt_gain), and the scenario
    changed by ``scenario_text`` (YAML, e.g. a model error)."""
    config = SwingUpConfig(
        energy_gain=gains.energy_gain,
        energy_sine_gain=gains.energy_sine_gain,
        energy_sine_limit=gains.energy_sine_limit,
        kp=gains.kp,
        kd=gains.kd,
        top_kp=gains.kp if gains.top_kp is None else gains.top_kp,
        top_power=gains.top_power,
        target="lqr",
        **config_fields,
    )
    scenario = load_scenario("swing-up")
    if scenario_text:
        scenario = merge_yaml(scenario, scenario_text)
    return dataclasses.replace(
        scenario,
        x0=[float(v) for v in x0],
        duration=duration,
        torque_limit=torque_limit,
        controllers=["swingup_lqr"],
        controller_configs={"swingup_lqr": config},
    )


def run(x0, *, gains=SHIPPED_GAINS, duration: float = 30.0, scenario_text: str | None = None, **config_fields):
    """One run in the project's loop. Returns (scenario, handoff, the swingup controller, trajectory)."""
    scenario = swing_up_scenario(
        x0,
        duration=duration,
        torque_limit=gains.torque_limit,
        gains=gains,
        scenario_text=scenario_text,
        **config_fields,
    )
    scenario, design, controllers = prepare(scenario)
    controller = controllers["swingup_lqr"]
    certificate = certify(scenario)
    handoff = HandOff(K=design.K[0], P=certificate.P_array, rho=certificate.rho, torque_limit=gains.torque_limit)
    return scenario, handoff, controller, simulate(scenario=scenario, controller=controller)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--starts", type=int, default=20)
    parser.add_argument("--duration", type=float, default=30.0)
    parser.add_argument("--seed", type=int, default=STARTS_SEED, help="seed of the perturbed starts")
    parser.add_argument(
        "--gains", default=None, help="KE,KS,AMAX,KP,KD,LIMIT instead of the shipped gains (AMAX may be inf)"
    )
    args = parser.parse_args(argv)
    gains = SHIPPED_GAINS
    if args.gains:
        ke, ks, amax, kp, kd, limit = (float(v) for v in args.gains.split(","))
        gains = SwingUpGains(
            energy_gain=ke, energy_sine_gain=ks, energy_sine_limit=amax, kp=kp, kd=kd, torque_limit=limit
        )
    print(f"gains: {dataclasses.asdict(gains)}")
    starts = np.vstack([[np.pi, 0.0, 0.0, 0.0], perturbed_starts(args.starts, seed=args.seed)])
    ok_count, entries, wall, cpu = 0, [], time.perf_counter(), time.process_time()
    for i, x0 in enumerate(starts):
        scenario, handoff, _, trajectory = run(x0, gains=gains, duration=args.duration)
        modes = modes_of(trajectory, handoff)
        entry = float(trajectory.t[int(np.argmax(modes == 1))]) if modes.any() else None
        ok = balanced(trajectory, dt=scenario.dt) and trajectory.stopped_at is None
        label = "hanging" if i == 0 else f"start {i - 1:2d}"
        entry_text = f"{entry:6.2f}" if entry is not None else "     -"
        print(f"{label}: balanced={ok!s:5} entry_s={entry_text} peak|u|={np.abs(trajectory.u).max():.3f}", flush=True)
        if i > 0:
            ok_count += ok
            if ok:
                entries.append(entry)
    print(f"perturbed starts balanced: {ok_count}/{len(starts) - 1}")
    if entries:
        print(f"entry time over balanced perturbed starts: median {np.median(entries):.2f} s, max {max(entries):.2f} s")
    print(f"{time.perf_counter() - wall:.1f} s wall, {time.process_time() - cpu:.1f} s CPU", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
