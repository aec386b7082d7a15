"""The scenario schema, its validation, and the metric definitions."""

import dataclasses
import math

import numpy as np
import pytest

from acrobot_drake.metrics import compute_metrics, settling_time
from acrobot_drake.paper import EXPERIMENT
from acrobot_drake.scenario import Scenario, ScenarioError, dump_scenario, load_scenario, validate
from acrobot_drake.simulate import Trajectory


def test_shipped_paper_scenario_equals_the_defaults():
    assert load_scenario("paper") == Scenario()


def test_default_scenario_is_the_papers_experiment():
    sc = Scenario()
    assert tuple(sc.x0) == EXPERIMENT["x0"]
    assert sc.dt == EXPERIMENT["dt"] and sc.duration == EXPERIMENT["duration"]
    assert sc.mpc.horizon == sc.mpc_paper.horizon == EXPERIMENT["horizon"]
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
        ("mpc: {horizn: 3}\n", "horizn"),
        ("dt: [1, 2]\n", "dt"),
        ("mpc: {horizon: 2.5}\n", "horizon"),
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
        validate(dataclasses.replace(Scenario(), mpc=dataclasses.replace(Scenario().mpc, horizon=0)))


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
    tr = Trajectory("x", t, x, np.array([1.0, -2.0]), np.zeros(2), np.zeros(2, bool), np.zeros(4))
    Q = np.diag([10.0, 1.0, 10.0, 1.0])
    m = compute_metrics(tr, Q=Q, R=0.5, dt=0.1, solves=False)
    assert m["cost"] == pytest.approx(10.0 + 4.0 + 1.0 + 0.5 * (1.0 + 4.0))
    assert m["max_abs_u"] == 2.0
    assert "solve_time_ms" not in m
