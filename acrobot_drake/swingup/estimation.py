"""The estimation error along a seeded swing-up: the EKF against the upright steady-state filter.

    python -m acrobot_drake.swingup.estimation [--seed 1] [--controller swingup_lqr] [--scenario-text YAML]

Runs the ``swing-up-encoders`` scenario's controller (encoders + EKF) once, and prints the RMS and
max of x - x̂ per coordinate (angles wrapped) during the swing-up (mode 0) and after the hand-off
(mode 1), for

- the EKF in the loop;
- the steady-state filter designed at the upright, replayed offline on the *same* readings and
  applied torques (the same trajectory: a like-for-like comparison of the two filters);
- the loop run with the steady-state filter instead (the ``encoders`` scenario's filter; its own
  trajectory: it never hands off, so only its swing-up rows exist).

It also prints the EKF's normalised estimation error squared (e^T P^-1 e, P the filter's own
covariance, replayed offline from the logged readings and torques), whose mean is 4 for a
consistent filter on four states, and how far the EKF's measurement-update gain is from the
steady-state filter's after the hand-off (max over a window of ||L_k - L|| / ||L||, Frobenius).
"""

import argparse
import dataclasses
import time

import numpy as np

from acrobot_drake.checks import ScenarioError
from acrobot_drake.comparison import prepare
from acrobot_drake.linearization import upright_linear_model
from acrobot_drake.loop import build, run
from acrobot_drake.loop.ekf import ExtendedKalmanFilter, initial_covariance
from acrobot_drake.loop.estimator import EKF_ONLY_FIELDS, EstimatorConfig, design_kalman
from acrobot_drake.scenario import load_scenario, merge_yaml
from acrobot_drake.state import PUBLIC_STATE_NAMES, wrap_angles

SCENARIO = "swing-up-encoders"


def run_one(scenario, controller: str):
    scenario = dataclasses.replace(scenario, controllers=[controller])
    scenario, _, controllers = prepare(scenario)
    return scenario, run(build(scenario=scenario, controller=controllers[controller]), scenario=scenario)


def errors(x: np.ndarray, x_hat: np.ndarray) -> np.ndarray:
    """(K, 4) x - x̂ with the angle differences wrapped to [-pi, pi]."""
    return wrap_angles(x - x_hat)


def steady_state_design(scenario):
    """The upright steady-state filter with the scenario's noise model and sensor delay."""
    cfg = scenario.estimator
    return design_kalman(
        model=upright_linear_model(scenario.dt),
        process_noise_std=np.asarray(cfg.process_noise_std),
        measurement_noise_std=np.asarray(cfg.measurement_noise_std),
        delay_steps=scenario.sensors.delay_steps,
    )


def replay_steady_state(scenario, trajectory) -> np.ndarray:
    """The upright steady-state filter's estimates (K, 4) on a run's logged readings and torques."""
    cfg = scenario.estimator
    design = steady_state_design(scenario)
    memory = design.initial_memory(np.asarray(cfg.initial_estimate))
    out = []
    for k, y in enumerate(trajectory.signals["y"]):
        memory = design.step(memory, y, trajectory.u[k - 1] if k else 0.0, first=k == 0)
        out.append(memory)
    return np.array(out)


def replay_ekf(scenario, trajectory) -> tuple[np.ndarray, np.ndarray]:
    """The EKF's estimates (K, 4) and covariances (K, 4, 4) replayed from a run's logs."""
    cfg = scenario.estimator
    return ExtendedKalmanFilter.for_scenario(scenario).replay(
        cfg.initial_estimate, initial_covariance(cfg.initial_std), trajectory.signals["y"], trajectory.u
    )


def ekf_gains(scenario, trajectory) -> np.ndarray:
    """(K, 4, 2) the EKF's measurement-update gain on the state at each step, replayed from a run's logged
    readings (taken with no delay) and torques; row 0 uses the initial covariance as the prior."""
    if scenario.sensors.delay_steps != 0:
        raise ScenarioError("the gain comparison is for readings with no delay (sensors.delay_steps: 0)")
    cfg = scenario.estimator
    ekf = ExtendedKalmanFilter.for_scenario(scenario)
    x, P = ekf.replay(
        cfg.initial_estimate, initial_covariance(cfg.initial_std), trajectory.signals["y"], trajectory.u, full=True
    )
    gains = [ekf.gain(ekf.initial_covariance(cfg.initial_std))]
    for k in range(1, len(x)):
        _, prior = ekf.predict(x[k - 1], P[k - 1], trajectory.u[k - 1])
        gains.append(ekf.gain(prior))
    return np.array(gains)[:, :4, :]


def table(label: str, e: np.ndarray, mode: np.ndarray | None) -> None:
    parts = [("swing-up", mode == 0), ("after hand-off", mode == 1)] if mode is not None else [("all", None)]
    for part, rows in parts:
        sub = e if rows is None else e[rows]
        if sub.shape[0] == 0:
            print(f"  {label:38s} {part:15s} (no rows)")
            continue
        rms = np.sqrt(np.mean(sub**2, axis=0))
        mx = np.abs(sub).max(axis=0)
        cells = "  ".join(f"{n} {r:.2e}/{m:.2e}" for n, r, m in zip(PUBLIC_STATE_NAMES, rms, mx, strict=True))
        print(f"  {label:38s} {part:15s} {sub.shape[0]:5d} rows  RMS/max: {cells}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="python -m acrobot_drake.swingup.estimation", description=__doc__.split("\n\n")[0]
    )
    parser.add_argument("--seed", type=int, default=None, help="the encoder noise seed (default: the scenario's)")
    parser.add_argument(
        "--controller",
        default="swingup_lqr",
        help=f"a swingup instance of the {SCENARIO} scenario (default swingup_lqr)",
    )
    parser.add_argument(
        "--scenario-text",
        default=None,
        metavar="YAML",
        help=f"YAML merged onto the {SCENARIO} scenario, e.g. '{{estimator: {{mass_scale_std: [0, 0]}}}}'",
    )
    args = parser.parse_args(argv)
    wall, cpu = time.perf_counter(), time.process_time()
    base = load_scenario(SCENARIO)
    if args.scenario_text:
        try:
            base = merge_yaml(base, args.scenario_text)
        except ScenarioError as error:
            parser.exit(2, f"{parser.prog}: error: {error}\n")
    if args.seed is not None:
        base = dataclasses.replace(base, seed=args.seed)
    try:
        scenario, ekf_run = run_one(base, args.controller)
    except ScenarioError as error:
        parser.exit(2, f"{parser.prog}: error: {error}\n")
    if "mode" not in ekf_run.signals:
        parser.exit(2, f"{parser.prog}: error: --controller {args.controller!r} logs no mode: not a swingup instance\n")
    mode = ekf_run.signals["mode"].astype(int).ravel()
    handed = np.flatnonzero(mode == 1)
    print(
        f"{SCENARIO}, {args.controller}, seed {scenario.seed}: hand-off at "
        f"{ekf_run.t[handed[0]] if handed.size else None} s, {len(ekf_run.t)} steps"
    )
    table("EKF (in the loop)", errors(ekf_run.x, ekf_run.signals["x_hat"]), mode)
    table("steady-state filter, same readings", errors(ekf_run.x, replay_steady_state(scenario, ekf_run)), mode)
    x_replay, P = replay_ekf(scenario, ekf_run)
    print(f"  EKF replayed offline equals the logged estimate: {np.array_equal(x_replay, ekf_run.signals['x_hat'])}")
    e = errors(ekf_run.x, ekf_run.signals["x_hat"])
    nees = np.einsum("ki,kij,kj->k", e, np.linalg.inv(P), e)
    for part, rows in (("swing-up", mode == 0), ("after hand-off", mode == 1)):
        if rows.any():
            print(
                f"  EKF NEES e^T P^-1 e, {part}: mean {nees[rows].mean():.3f} (4 if consistent), "
                f"median {np.median(nees[rows]):.3f}, p99 {np.percentile(nees[rows], 99):.2f}"
            )
    if handed.size and scenario.sensors.delay_steps == 0:
        L_ss = steady_state_design(scenario).L
        gaps = np.linalg.norm(ekf_gains(scenario, ekf_run) - L_ss, axis=(1, 2)) / np.linalg.norm(L_ss)
        t_off = ekf_run.t - ekf_run.t[handed[0]]
        for label, rows in (("first second", (t_off >= 0) & (t_off < 1.0)), ("after 5 s", t_off >= 5.0)):
            if rows.any():
                print(f"  EKF gain vs the steady-state gain after the hand-off, {label}: max {gaps[rows].max():.2%}")
    # The same noise model in the steady-state filter; the EKF's own settings back to their defaults.
    defaults = EstimatorConfig()
    ekf_only = {name: getattr(defaults, name) for name in EKF_ONLY_FIELDS}
    steady = dataclasses.replace(
        scenario, estimator=dataclasses.replace(scenario.estimator, kind="steady_state", **ekf_only)
    )
    _, ss_run = run_one(steady, args.controller)
    ss_mode = ss_run.signals["mode"].astype(int).ravel()
    print(f"  steady-state filter in the loop: hand-off: {bool((ss_mode == 1).any())}")
    table("steady-state filter (in the loop)", errors(ss_run.x, ss_run.signals["x_hat"]), ss_mode)
    print(f"{time.perf_counter() - wall:.1f} s wall, {time.process_time() - cpu:.1f} s CPU (shared machine: noisy)")


if __name__ == "__main__":
    main()
