"""The scenario schema, its validation, and the metric definitions."""

import dataclasses
import math

import numpy as np
import pytest

from acrobot_drake.controllers.mpc import MpcConfig
from acrobot_drake.loop import Trajectory
from acrobot_drake.paper.reported import EXPERIMENT
from acrobot_drake.results.metrics import (
    SUCCESS_BAND_RAD,
    balanced,
    compute_metrics,
    settling_time,
    torque_limit_fraction,
)
from acrobot_drake.scenario import (
    Scenario,
    ScenarioError,
    TorquePulse,
    dump_scenario,
    load_scenario,
    named_scenarios,
    validate,
)


def test_shipped_paper_scenario_equals_the_defaults():
    # The shipped file spells out every controller's config; resolved, the
    # defaults are the same scenario.
    assert validate(load_scenario("paper")) == validate(Scenario())


def test_default_scenario_is_the_papers_experiment():
    sc = Scenario()
    assert tuple(sc.x0) == EXPERIMENT["x0"]
    assert sc.dt == EXPERIMENT["dt"] and sc.duration == EXPERIMENT["duration"]
    configs = validate(sc).controller_configs
    assert configs["mpc"].horizon == configs["mpc_paper"].horizon == EXPERIMENT["horizon"]
    assert sc.controllers == ["lqr", "mpc", "mpc_paper"]


def test_dump_then_load_round_trips(tmp_path):
    sc = dataclasses.replace(Scenario(), x0=[0.1, 0.2, -0.3, 0.4], torque_limit=3.5, controllers=["mpc"])
    path = tmp_path / "s.yaml"
    path.write_text(dump_scenario(sc))
    assert load_scenario(path) == sc
    # an infinite torque limit survives the trip as YAML's .inf
    path.write_text(dump_scenario(Scenario()))
    assert math.isinf(load_scenario(path).torque_limit)


@pytest.mark.parametrize(
    "yaml_text, fragment",
    [
        ("horizn: 3\n", "horizn"),
        ("controller_configs: {mpc: !MpcConfig {horizn: 3}}\n", "horizn"),
        ("dt: [1, 2]\n", "dt"),
        ("controller_configs: {mpc: !MpcConfig {horizon: 2.5}}\n", "horizon"),
        ("controller_configs: {mpc: {horizon: 50}}\n", "YAML tag"),
        ("controller_configs: {mpc: !NoSuchConfig {}}\n", "NoSuchConfig"),
    ],
)
def test_bad_yaml_is_a_scenario_error_naming_the_key(tmp_path, yaml_text, fragment):
    path = tmp_path / "bad.yaml"
    path.write_text(yaml_text)
    with pytest.raises(ScenarioError, match=fragment):
        load_scenario(path)


@pytest.mark.parametrize(
    "change, fragment",
    [
        ({"x0": [0.0, 0.0, 0.0]}, "x0"),
        ({"x0": [0.0, float("nan"), 0.0, 0.0]}, "x0"),
        ({"dt": 0.0}, "dt"),
        ({"dt": -0.01}, "dt"),
        ({"duration": 0.0}, "duration"),
        ({"Q": np.diag([1.0, 1.0, -1.0, 1.0]).tolist()}, "positive semi-definite"),
        ({"Q": [[1.0, 2.0, 0, 0], [0, 1.0, 0, 0], [0, 0, 1.0, 0], [0, 0, 0, 1.0]]}, "symmetric"),
        ({"R": 0.0}, "R must be positive definite"),
        ({"R": -1.0}, "R must be positive definite"),
        ({"torque_limit": -1.0}, "torque_limit"),
        ({"torque_limit": 0.0}, "torque_limit"),
        ({"controllers": ["lqr", "pid"]}, "pid"),
        ({"controllers": []}, "controllers"),
    ],
)
def test_validate_names_the_bad_value(change, fragment):
    with pytest.raises(ScenarioError, match=fragment):
        validate(dataclasses.replace(Scenario(), **change))


def test_validate_rejects_horizons_below_one():
    with pytest.raises(ScenarioError, match="mpc.horizon"):
        validate(dataclasses.replace(Scenario(), controller_configs={"mpc": MpcConfig(horizon=0)}))


def test_settling_time_of_a_known_signal():
    # |s| = 1, 0.5, 0.03, 0.01, 0 at t = 0..0.4 s: the last sample above 2% of
    # the peak (0.02) is 0.03 at t = 0.2, so it settles at t = 0.3 s.
    t = np.arange(5) * 0.1
    assert settling_time(t, np.array([1.0, -0.5, 0.03, 0.01, 0.0]), dt=0.1) == pytest.approx(0.3)
    assert settling_time(t, np.array([1.0, 0.5, 0.0, 0.0, 0.5]), dt=0.1) is None
    assert settling_time(t, np.zeros(5), dt=0.1) == 0.0


def test_cost_metric_is_the_quadratic_sum():
    t = np.array([0.0, 0.1])
    x = np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 2.0, 0.0, 1.0]])
    tr = _trajectory(t, x, np.array([1.0, -2.0]))
    Q = np.diag([10.0, 1.0, 10.0, 1.0])
    m = compute_metrics(tr, Q=Q, R=0.5, dt=0.1, solves=False)
    assert m["cost"] == pytest.approx(10.0 + 4.0 + 1.0 + 0.5 * (1.0 + 4.0))
    assert m["max_abs_u"] == 2.0
    assert "solve_time_ms" not in m


def _trajectory(t, x, u, **signals):
    """A logged run built by hand: no solve time, no fallback, x(T) = 0."""
    zeros = np.zeros(t.size)
    return Trajectory("x", t, x, u, np.zeros(4), signals={"solve_time": zeros, "fallback": zeros, **signals})


def _with(**nested):
    """The default scenario with nested fields replaced, e.g. sensors={"noise_std": -1}."""
    sc = Scenario()
    changes = {}
    for field, value in nested.items():
        current = getattr(sc, field)
        changes[field] = dataclasses.replace(current, **value) if isinstance(value, dict) else value
    return dataclasses.replace(sc, **changes)


_ON = {"enabled": True}


@pytest.mark.parametrize(
    "scenario, fragment",
    [
        (_with(seed=-1), "seed"),
        (_with(seed=1.5), "seed"),
        (_with(computation_delay=1), "computation_delay"),
        (_with(estimator=_ON, sensors={"counts_per_revolution": -4}), "sensors.counts_per_revolution"),
        (_with(estimator=_ON, sensors={"noise_std": -0.1}), "sensors.noise_std"),
        (_with(estimator=_ON, sensors={"noise_std": float("nan")}), "sensors.noise_std"),
        (_with(estimator=_ON, sensors={"delay_steps": 2}), "sensors.delay_steps"),
        (_with(sensors={"noise_std": 0.01}), "estimator.enabled is false"),
        (_with(estimator={"enabled": True, "process_noise_std": [1.0, 1.0, 1.0]}), "estimator.process_noise_std"),
        (_with(estimator={"enabled": True, "process_noise_std": [1.0, -1.0, 1.0, 1.0]}), "process_noise_std"),
        (_with(estimator={"enabled": True, "measurement_noise_std": [0.0, 1e-3]}), "measurement_noise_std"),
        (_with(estimator={"enabled": True, "initial_estimate": [0.0, float("inf"), 0.0, 0.0]}), "initial_estimate"),
        (_with(disturbances={"bias_torque": [0.1]}), "disturbances.bias_torque"),
        (_with(disturbances={"pulses": [TorquePulse(link=3, torque=1.0)]}), r"pulses\[0\].link"),
        (_with(disturbances={"pulses": [TorquePulse(start=-0.01)]}), r"pulses\[0\].start"),
        (_with(disturbances={"pulses": [TorquePulse(start=0.015)]}), "whole number of periods"),
        (_with(disturbances={"pulses": [TorquePulse(duration=0.0)]}), r"pulses\[0\].duration"),
        (_with(disturbances={"pulses": [TorquePulse(torque=float("nan"))]}), r"pulses\[0\].torque"),
        (_with(model_error={"mass_scale": [1.0, 0.0]}), "model_error.mass_scale"),
        (_with(model_error={"com_scale": [1.0]}), "model_error.com_scale"),
        (_with(model_error={"inertia_scale": [1.0, -2.0]}), "model_error.inertia_scale"),
        (_with(description="two\nlines"), "description"),
    ],
)
def test_validate_names_the_bad_new_field(scenario, fragment):
    with pytest.raises(ScenarioError, match=fragment):
        validate(scenario)


def test_every_shipped_scenario_loads_validates_describes_itself_and_round_trips(tmp_path):
    shipped = named_scenarios()
    assert {"paper", "encoders", "torque-limited", "push", "model-error", "realistic"} <= set(shipped)
    for name, path in shipped.items():
        sc = validate(load_scenario(path))
        assert sc.name == name, f"{path}: name {sc.name!r} differs from the file name"
        assert sc.description and sc.description != Scenario().description or name == "paper", name
        # written next to the results, it loads back as the same run (pulses included)
        (tmp_path / f"{name}.yaml").write_text(dump_scenario(sc))
        assert load_scenario(tmp_path / f"{name}.yaml") == sc, name


def test_unknown_nested_key_in_new_sections_is_an_error(tmp_path):
    path = tmp_path / "bad.yaml"
    path.write_text("estimator: {enabled: true, gain: 3}\n")
    with pytest.raises(ScenarioError, match="gain"):
        load_scenario(path)


def test_success_band_and_torque_limit_fraction_of_known_signals():
    # 200 steps at dt = 0.01 s; the success window is the last 100.
    t = 0.01 * np.arange(200)
    x = np.zeros((200, 4))
    x[:100, 0] = 1.0  # far from upright early on: allowed
    tr = _trajectory(t, x, np.zeros(200))
    assert balanced(tr, dt=0.01)
    x2 = x.copy()
    x2[150, 2] = SUCCESS_BAND_RAD * 1.01  # once outside the band in the window
    assert not balanced(dataclasses.replace(tr, x=x2), dt=0.01)
    x3 = x.copy()
    x3[120:, 0] = 2 * np.pi  # a full turn is upright again (angles wrapped)
    assert balanced(dataclasses.replace(tr, x=x3), dt=0.01)
    assert not balanced(dataclasses.replace(tr, stopped_at=1.5), dt=0.01)
    u = np.array([3.0, -3.0, 2.9999999, 1.0, 0.0, -2.0, 3.0, 0.5])
    assert torque_limit_fraction(u, 3.0) == 4 / 8  # 2.9999999 is at the limit within 1e-6 relative
    assert torque_limit_fraction(u, math.inf) == 0.0


def test_estimation_rms_wraps_angle_differences():
    t = np.array([0.0, 0.1])
    x = np.array([[np.pi - 0.01, 1.0, 0.0, 0.0], [0.0, -1.0, 0.0, 0.0]])
    x_hat = np.array([[-np.pi + 0.01, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])
    tr = _trajectory(t, x, np.zeros(2), x_hat=x_hat)
    rms = compute_metrics(tr, Q=np.eye(4), R=1.0, dt=0.1, solves=False)["estimation_rms"]
    # q1 differs by 0.02 rad across the +-pi seam (not 2 pi - 0.02).
    assert rms["q1"] == pytest.approx(np.sqrt(0.02**2 / 2), rel=1e-9)
    assert rms["q1dot"] == pytest.approx(np.sqrt((1.0 + 4.0) / 2), rel=1e-12)
