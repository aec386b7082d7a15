"""The ``swingup`` controller kind: hand-off only inside the proven set, balance once handed off,
the torque limit, the exit rule, fresh Contexts, refusing ``nmpc``, and the shipped scenario."""

import dataclasses

import numpy as np
import pytest

from acrobot_drake.checks import ScenarioError
from acrobot_drake.comparison import prepare, run_comparison
from acrobot_drake.controllers import KINDS
from acrobot_drake.controllers.swingup import SwingUpConfig
from acrobot_drake.loop import build, run
from acrobot_drake.roa import boundary_samples, certify
from acrobot_drake.scenario import load_scenario, merge_yaml, validate

LIMIT = 5.0  # N*m, the swing-up scenario's


def _recomputed_modes(x: np.ndarray, certificate, exit_factor: float) -> np.ndarray:
    """The mode sequence of the rule in the module docstring, recomputed from logged states with
    the certificate's own ``level`` (independent of the controller's)."""
    mode, modes = 0, []
    for xk in x:
        level = certificate.level(xk)
        if mode == 0 and level <= certificate.rho:
            mode = 1
        elif mode == 1 and level > exit_factor * certificate.rho:
            mode = 0
        modes.append(mode)
    return np.array(modes, dtype=float)


def test_nmpc_as_target_is_refused_naming_the_field():
    scenario = load_scenario("swing-up")
    bad = dataclasses.replace(scenario, controllers=["su"], controller_configs={"su": SwingUpConfig(target="nmpc")})
    with pytest.raises(ScenarioError, match=r"controller_configs\.su\.target 'nmpc'.*no set is proven"):
        validate(bad)
    # The same through YAML, as a user types it.
    with pytest.raises(ScenarioError, match=r"controller_configs\.swingup_mpc\.target"):
        validate(merge_yaml(scenario, "{controller_configs: {swingup_mpc: !SwingUpConfig {target: nmpc}}}"))
    with pytest.raises(ScenarioError, match=r"controller_configs\.su\.exit_factor"):
        validate(dataclasses.replace(bad, controller_configs={"su": SwingUpConfig(exit_factor=0.5)}))


def test_one_built_diagram_rerun_from_fresh_contexts_gives_identical_logs():
    # mpc target: its mode and working set are discrete state. A run from inside the certified set ends in
    # balance mode (mode 1 from step 0); if the mode leaked into the next run, the run from hanging would start
    # balancing with the LQR law and its logs would differ.
    scenario = merge_yaml(load_scenario("swing-up"), "{duration: 1.0, controllers: [swingup_mpc]}")
    scenario, _, controllers = prepare(scenario)
    built = build(scenario=scenario, controller=controllers["swingup_mpc"])
    first = run(built)
    inside = boundary_samples(certify(scenario), 1, seed=3, scale=0.25)[0]
    elsewhere = run(built, x0=inside)
    second = run(built)
    assert elsewhere.signals["mode"][-1] == 1.0 and first.signals["mode"].max() == 0.0
    np.testing.assert_array_equal(first.x, second.x)
    np.testing.assert_array_equal(first.u, second.u)
    np.testing.assert_array_equal(first.x_final, second.x_final)
    for name in first.signals:
        if name != "solve_time":  # wall clock
            np.testing.assert_array_equal(first.signals[name], second.signals[name], err_msg=name)


def test_nmpc_capture_is_the_rti_step_warm_from_its_context_and_cold_at_each_entry():
    # From a state at 10 rho (inside the capture's 100 rho, outside the hand-off set), the swing-up mode runs the
    # NMPC capture. Recomputed independently with the RTI core (the nmpc kind's defaults) from the logged states:
    # cold at the first step, then warm from the previous step's plan, until the hand-off. Same inputs, same
    # arithmetic: the torques must be equal bit for bit. Then a run from elsewhere and a rerun: identical logs
    # (the plan lives in the Context).
    from acrobot_drake.controllers.nmpc import NmpcConfig, make_rti, on_branch_of
    from acrobot_drake.state import wrap_angles

    scenario = load_scenario("swing-up")
    certificate = certify(scenario)
    x0 = [float(v) for v in boundary_samples(certificate, 1, seed=0, scale=10.0)[0]]
    scenario = merge_yaml(scenario, f"{{duration: 0.6, x0: {x0}, controllers: [swingup_lqr]}}")
    scenario, design, controllers = prepare(scenario)
    built = build(scenario=scenario, controller=controllers["swingup_lqr"])
    trajectory = run(built)
    mode = trajectory.signals["mode"]
    handed = int(np.argmax(mode == 1.0))
    assert mode[0] == 0.0 and handed > 10  # captured for some steps, then handed off (measured: 39; not vacuous)
    assert not trajectory.signals["fallback"].any()
    rti = make_rti(NmpcConfig(), design=design, dt=scenario.dt)
    memory = None
    for k in range(handed):
        x = wrap_angles(trajectory.x[k])
        assert certificate.level(x) <= 100.0 * certificate.rho  # in the capture's set
        u, memory, info = rti.step(x, on_branch_of(memory, x))
        assert not info["fallback"]
        assert trajectory.u[k] == u, k
    elsewhere = run(built, x0=[float(v) for v in boundary_samples(certificate, 1, seed=3, scale=3.0)[0]])
    again = run(built)
    assert not np.array_equal(elsewhere.u, trajectory.u)
    np.testing.assert_array_equal(again.u, trajectory.u)
    np.testing.assert_array_equal(again.x, trajectory.x)
    np.testing.assert_array_equal(again.signals["mode"], mode)


def test_capture_choice_is_checked_naming_the_field():
    scenario = load_scenario("swing-up")
    with pytest.raises(ScenarioError, match=r"controller_configs\.swingup_lqr\.capture.*'mpc'"):
        validate(merge_yaml(scenario, "{controller_configs: {swingup_lqr: !SwingUpConfig {capture: mpc}}}"))


def test_exit_rule_hands_back_to_swing_up_only_beyond_its_factor():
    # From inside the set (balance mode from step 0), a 1 N*m, 0.1 s push on link 1 at 0.5 s throws the state out
    # of the set: the mode must stay balance while x'Sx <= 4 rho (the hysteresis; measured: up to 3.6 rho) and
    # switch to swing-up at the first sample beyond 4 rho, exactly as the rule recomputed from the logged states.
    scenario = load_scenario("swing-up")
    certificate = certify(scenario)
    x0 = [float(v) for v in boundary_samples(certificate, 1, seed=3, scale=0.25)[0]]
    scenario = merge_yaml(
        scenario,
        f"{{duration: 1.0, x0: {x0}, controllers: [swingup_lqr], "
        "disturbances: {pulses: [{link: 1, start: 0.5, duration: 0.1, torque: 1.0}]}}",
    )
    scenario, design, controllers = prepare(scenario)
    # The set it hands off in is the certificate's, as the target kind and the swingup kind state it.
    P, rho = controllers["swingup_lqr"].hand_off_set
    assert rho == certificate.rho and np.array_equal(P, certificate.P_array)
    for target in ("lqr", "mpc"):
        P_kind, rho_kind = KINDS["swingup"].invariant_set(
            SwingUpConfig(target=target), design=design, scenario=scenario
        )
        assert rho_kind == certificate.rho and np.array_equal(P_kind, certificate.P_array)
    trajectory = run(build(scenario=scenario, controller=controllers["swingup_lqr"]))
    mode = trajectory.signals["mode"]
    np.testing.assert_array_equal(mode, _recomputed_modes(trajectory.x, certificate, 4.0))
    levels = np.array([certificate.level(x) for x in trajectory.x]) / certificate.rho
    assert mode[0] == 1.0 and 0.0 in mode  # it did hand back: the test is not vacuous
    back = int(np.argmax(mode == 0.0))
    assert levels[back] > 4.0 and np.all(levels[:back] <= 4.0)
    assert levels[:back].max() > 1.0  # balance mode continued outside the set (the uncertified part)


@pytest.fixture(scope="module")
def swing_up():
    """The shipped swing-up scenario, both targets, through run_comparison (as compare runs it)."""
    return run_comparison(scenario=load_scenario("swing-up"))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["swingup_lqr", "swingup_mpc"])
def test_hand_off_happens_only_inside_the_proven_set(swing_up, name):
    trajectory = swing_up.trajectories[name]
    certificate = certify(swing_up.scenario)
    mode = trajectory.signals["mode"]
    inside = np.array([certificate.contains(x) for x in trajectory.x])
    first = int(np.argmax(mode == 1.0))
    assert mode[first] == 1.0, "never handed off"
    assert inside[first]  # the hand-off step's state is in the set
    assert not inside[:first].any()  # and it was handed off at the first sample inside
    # Every switch into balance is at a state inside the set (here there is one), and the whole logged mode is
    # the rule applied to the logged states.
    entries = [k for k in range(len(mode)) if mode[k] == 1.0 and (k == 0 or mode[k - 1] == 0.0)]
    assert all(inside[k] for k in entries)
    np.testing.assert_array_equal(mode, _recomputed_modes(trajectory.x, certificate, 4.0))
    # The report's swing-up time is that step's time.
    assert swing_up.metrics[name]["first_mode_change_s"] == pytest.approx(trajectory.t[first], abs=1e-12)
    assert swing_up.metrics[name]["mode_changes"] == 1


@pytest.mark.slow
@pytest.mark.parametrize("name", ["swingup_lqr", "swingup_mpc"])
def test_once_handed_off_it_stays_in_the_set_and_balances(swing_up, name):
    trajectory = swing_up.trajectories[name]
    certificate = certify(swing_up.scenario)
    K = certificate.K_array
    mode = trajectory.signals["mode"]
    first = int(np.argmax(mode == 1.0))
    assert np.all(mode[first:] == 1.0)  # undisturbed, it never leaves balance mode
    assert all(certificate.contains(x) for x in trajectory.x[first:])  # the set is invariant along the run
    # Inside the set both targets apply u = -K x, unsaturated: for lqr by the limit level, for mpc because the
    # LQR plan is feasible there (the argument of the module docstring; this checks its conclusion). Tolerance
    # 1e-9 N*m: the active-set solve returns -K x0 up to rounding (measured: 0 for mpc, 7e-15 for lqr here).
    u_lqr = -trajectory.x[first:] @ K
    np.testing.assert_allclose(trajectory.u[first:], u_lqr, rtol=0, atol=1e-9)
    assert np.abs(u_lqr).max() < LIMIT
    assert swing_up.metrics[name]["success"] is True
    assert swing_up.metrics[name]["fallbacks"] == 0
    assert np.abs(trajectory.x_final).max() < 1e-6  # at the upright (measured 3.7e-12 after ~12 s of balance)


@pytest.mark.slow
@pytest.mark.parametrize("name", ["swingup_lqr", "swingup_mpc"])
def test_the_torque_limit_is_never_exceeded(swing_up, name):
    u = swing_up.trajectories[name].u
    assert np.abs(u).max() <= LIMIT  # exactly: the law clips, and the loop's Saturation too
    assert np.abs(u).max() == LIMIT  # the swing-up does use the whole limit: the check is not vacuous
    assert swing_up.metrics[name]["max_abs_u"] == np.abs(u).max()


@pytest.mark.parametrize(
    ("args", "named"),
    [
        (["--starts", "0"], "--starts"),
        (["--std", "-1"], "--std"),
        (["--scenario-text", "{controllers: [nope]}"], "nope"),
    ],
)
def test_montecarlo_refuses_bad_input_with_one_line_naming_it(args, named, capsys):
    from acrobot_drake.swingup.montecarlo import main

    assert main(args) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and named in err[0]


def test_montecarlo_csv_holds_each_start_and_its_logged_outcome(tmp_path, capsys):
    # Two 2 s runs: too short to swing up, so neither is handed off nor balanced (the hanging acrobot is not
    # within 0.1 rad of upright); the CSV's starts are the seeded ones (independently drawn here), to the 9
    # digits written, and a PNG path that is a folder fails with one line before anything is written.
    from acrobot_drake.swingup.montecarlo import CSV_COLUMNS, main
    from acrobot_drake.swingup.starts import perturbed_starts

    csv_path = tmp_path / "mc.csv"
    assert (
        main(
            ["--starts", "2", "--seed", "4", "--duration", "2", "--controllers", "swingup_lqr", "--csv", str(csv_path)]
        )
        == 0
    )
    lines = csv_path.read_text().strip().splitlines()
    assert lines[0].split(",") == list(CSV_COLUMNS) and len(lines) == 3
    rows = [line.split(",") for line in lines[1:]]
    np.testing.assert_allclose([[float(v) for v in r[2:6]] for r in rows], perturbed_starts(2, seed=4), rtol=1e-8)
    assert [r[6] for r in rows] == ["0", "0"] and [r[7] for r in rows] == ["", ""]
    capsys.readouterr()
    (tmp_path / "folder.png").mkdir()
    other = tmp_path / "other.csv"
    args = ["--starts", "1", "--duration", "0.1", "--controllers", "swingup_lqr", "--png", str(tmp_path / "folder.png")]
    assert main([*args, "--csv", str(other)]) == 2
    assert "folder" in capsys.readouterr().err and not other.exists()
