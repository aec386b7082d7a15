"""Early stopping ends a run once its outcome is known, and changes no label."""

import dataclasses

import numpy as np
import pytest

from acrobot_drake.comparison import prepare
from acrobot_drake.loop import build, run
from acrobot_drake.results.metrics import balanced
from acrobot_drake.scenario import Scenario, ScenarioError, merge_yaml, validate

#: Starts at 3 N*m that the clipped LQR saves and that it loses (measured here:
#: the first two balance, the last two fall).
STARTS = ([0.01, 0.0, -0.02, 0.0], [-0.015, 0.0, 0.03, 0.05], [0.06, 0.0, 0.0, 0.0], [0.0, 0.0, 0.15, 0.0])


@pytest.mark.slow
@pytest.mark.parametrize("kind", ["lqr", "mpc"])
def test_early_stopping_changes_no_label(kind, design):
    # The balanced set here is a small sublevel set of the DARE's S (level
    # 1e-4: |x| of about 1e-3 near upright), from where every run of these
    # controllers stays balanced; the certified set of acrobot_drake.roa is
    # the one sweeps use. Lost: an angle beyond 1 rad.
    full = validate(merge_yaml(Scenario(), f"{{controllers: [{kind}], torque_limit: 3.0, duration: 5.0}}"))
    early = dataclasses.replace(
        full,
        early_stop=dataclasses.replace(
            full.early_stop, enabled=True, lost_angle=1.0, balanced_P=design.S.tolist(), balanced_rho=1e-4
        ),
    )
    labels = {}
    for name, sc in (("full", full), ("early", early)):
        sc, _, controllers = prepare(sc)
        built = build(scenario=sc, controller=controllers[kind])
        labels[name] = [run(built, x0=np.array(x0)) for x0 in STARTS]
    for x0, a, b in zip(STARTS, labels["full"], labels["early"], strict=True):
        assert a.stopped_at is None  # the full runs run to the end
        assert b.stop_reason in ("lost", "balanced"), (x0, b.stop_reason)
        assert balanced(a, dt=0.01) == balanced(b, dt=0.01) == (b.stop_reason == "balanced"), x0
        # The early run is the full run's beginning, bit for bit.
        np.testing.assert_array_equal(b.x, a.x[: b.t.size])
    outcomes = [b.stop_reason for b in labels["early"]]
    assert outcomes == ["balanced", "balanced", "lost", "lost"], outcomes
    # Every run ends before its 5 s (measured: the balanced ones by 3.6 s in
    # this small set, the lost ones within 1 s).
    assert max(b.stopped_at for b in labels["early"]) < 5.0


def test_bad_early_stop_settings_name_the_field():
    for text, fragment in (
        ("{early_stop: {lost_angle: -1.0}}", "early_stop.lost_angle"),
        ("{early_stop: {balanced_P: [[1, 0], [0, 1]], balanced_rho: 1.0}}", "early_stop.balanced_P"),
        ("{early_stop: {balanced_P: [[1,0,0,0],[0,1,0,0],[0,0,1,0],[0,0,0,-1]], balanced_rho: 1.0}}", "positive"),
    ):
        with pytest.raises(ScenarioError, match=fragment):
            validate(merge_yaml(Scenario(), text))
