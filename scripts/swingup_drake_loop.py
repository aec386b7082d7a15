"""Swing-up from hanging with hand-off to clipped LQR, in the project's Drake closed loop.

A SCRIPT, not the package's controller (the lead builds the real combined
controller as a plug-in): :class:`SwingUpThenLqr` is a ``DiscreteController``
that applies :class:`acrobot_drake.swingup.SpongSwingUp` until the sampled,
wrapped state is inside the SOS-certified set {x^T S x <= rho}
(:func:`acrobot_drake.roa.certify`), then the clipped LQR; it hands back to the
swing-up law only beyond exit_factor * rho. The mode is discrete state.

    PYTHONPATH=$PWD python scripts/swingup_drake_loop.py [--starts 20] [--duration 30] [--seed 2026]

runs ``--starts`` seeded perturbed starts (``acrobot_drake.swingup.search.perturbed_starts``)
plus the exact hanging state at 5 N*m with the shipped gains, and prints, per
run, the swing-up time (first entry into the certified set), peak |u| and
whether it ended balanced (``acrobot_drake.metrics.balanced``).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys
import time

import numpy as np

from acrobot_drake.controllers import DiscreteController, Step
from acrobot_drake.design import design_for
from acrobot_drake.loop import simulate
from acrobot_drake.results.metrics import balanced
from acrobot_drake.roa import certify
from acrobot_drake.scenario import Scenario
from acrobot_drake.swingup import SpongSwingUp, SwingUpGains, model_from_urdf
from acrobot_drake.swingup.search import SHIPPED_GAINS, STARTS_SEED, HandOff, perturbed_starts


class SwingUpThenLqr(DiscreteController):
    """Swing-up law until the certified set, then clipped LQR (mode held as discrete state: 0 swing, 1 balance)."""

    def __init__(self, *, design, dt, law: SpongSwingUp, handoff: HandOff):
        super().__init__(dt=dt)
        self._law = law
        self._handoff = handoff
        self._mode_index = self.DeclareDiscreteState(1)
        self.DeclareStateOutputPort("mode", self._mode_index)

    def _compute(self, context, x, discrete_state):
        mode = context.get_discrete_state(self._mode_index).GetAtIndex(0)
        level = self._handoff.level(x)
        if mode == 0.0 and level <= self._handoff.rho:
            mode = 1.0
        elif mode == 1.0 and level > self._handoff.exit_factor * self._handoff.rho:
            mode = 0.0
        discrete_state.get_mutable_vector(self._mode_index).SetAtIndex(0, mode)
        if mode == 1.0:
            limit = self._handoff.torque_limit
            return Step(float(np.clip(-self._handoff.K @ x, -limit, limit)))
        return Step(self._law.torque(x))


def modes_of(trajectory, handoff: HandOff) -> np.ndarray:
    """The controller's mode at each logged step, recomputed from the logged states by the same rule."""
    mode, modes = 0, []
    for x in trajectory.x:
        level = handoff.level(x)
        if mode == 0 and level <= handoff.rho:
            mode = 1
        elif mode == 1 and level > handoff.exit_factor * handoff.rho:
            mode = 0
        modes.append(mode)
    return np.array(modes)


def swing_up_scenario(x0, *, duration: float = 30.0, torque_limit: float = 5.0) -> Scenario:
    return Scenario(
        name="swing-up",
        description="swing-up from hanging, hand-off to clipped LQR inside the SOS-certified set",
        x0=[float(v) for v in x0],
        duration=duration,
        torque_limit=torque_limit,
        controllers=["lqr"],
    )


def run(x0, *, gains=SHIPPED_GAINS, duration: float = 30.0):
    """One run in the project's loop. Returns (scenario, handoff, law, trajectory)."""
    scenario = swing_up_scenario(x0, duration=duration, torque_limit=gains.torque_limit)
    design = design_for(scenario)
    certificate = certify(scenario)
    handoff = HandOff(K=design.K[0], P=certificate.P_array, rho=certificate.rho, torque_limit=gains.torque_limit)
    law = SpongSwingUp(model=model_from_urdf(), gains=gains)
    controller = SwingUpThenLqr(design=design, dt=scenario.dt, law=law, handoff=handoff)
    controller.set_name("swingup_then_lqr")
    return scenario, handoff, law, simulate(scenario=scenario, controller=controller)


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
