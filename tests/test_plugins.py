"""Controllers and loop features as plug-ins; every mutable thing in the Context.

- One diagram run twice from fresh Contexts gives the same logs bit for bit,
  for every controller kind, also after a run that ended elsewhere (the MPC's
  working set and the encoders' noise live in the Context).
- A controller kind added to the registry runs, reports and plots with no
  other change; two instances of one kind run side by side with their own configs.
- A loop feature added to the feature list wires itself and names its CSV columns.
"""

import dataclasses

import numpy as np
import pytest
from logs_equal import assert_same_logs

from acrobot_drake import controllers
from acrobot_drake.bench.run import bench_scenario, build_parser
from acrobot_drake.cli import OneLineParser, add_scenario_arguments, scenario_from_args
from acrobot_drake.compare import build_parser as compare_parser
from acrobot_drake.comparison import prepare, run_comparison
from acrobot_drake.controllers import KINDS, ControllerKind, DiscreteController, Step
from acrobot_drake.loop import build, closed_loop, run
from acrobot_drake.loop.bus import LoopFeature, Signal
from acrobot_drake.qp import ReferenceMpcProblem
from acrobot_drake.results.logs import read_csv, write_csv
from acrobot_drake.results.report import format_report
from acrobot_drake.scenario import dump_scenario, load_scenario, merge_yaml, validate

_LOGGED = ("x", "u", "x_hat", "y", "fallback")


@pytest.mark.parametrize("kind", sorted(KINDS))
@pytest.mark.parametrize("scenario_name", ["torque-limited", "encoders"])
def test_one_diagram_run_from_fresh_contexts_gives_theassert_same_logs(kind, scenario_name):
    # 0.4 s at 3 N*m from the paper's x0: the MPC's plan is saturated over
    # many steps at the end of the run (its working set is not empty), so a
    # warm start leaking into the next run would change its first steps.
    sc = dataclasses.replace(load_scenario(scenario_name), duration=0.4, torque_limit=3.0, controllers=[kind])
    sc, design, built_controllers = prepare(sc)
    built = build(scenario=sc, controller=built_controllers[kind])
    first = run(built)
    elsewhere = run(built, x0=np.array([-0.01, 0.05, 0.02, 0.0]))  # another run in between
    second = run(built)
    assert_same_logs(first, second)
    assert not np.array_equal(elsewhere.x, first.x)
    if kind == "mpc" and scenario_name == "torque-limited":
        mpc = built.diagram.GetSubsystemByName("mpc")
        # The exact solver holds no per-step state; its working set lives in the Context. Solved at the last
        # logged state, the plan must hold steps at the limit for this test to bite.
        _, working, _ = mpc.problem.solve(first.x[-1])
        assert working.any(), "the last solve must end with steps held at the limit for this to bite"


@dataclasses.dataclass
class _HoldConfig:
    """A trivial controller kind for the plug-in test: holds ``torque`` N*m."""

    torque: float = 0.5


class _Hold(DiscreteController):
    def __init__(self, *, torque: float, dt: float):
        super().__init__(dt=dt)
        self._torque = torque

    def _compute(self, context, x, discrete_state) -> Step:
        return Step(self._torque)


_HOLD = ControllerKind(
    name="hold",
    config=_HoldConfig,
    build=lambda config, *, design, scenario: _Hold(torque=config.torque, dt=scenario.dt),
    description="holds a constant torque (a test plug-in)",
    validate=lambda config, *, scenario, label: None,
    describe=lambda config, *, design, scenario: f"u = {config.torque:g} N*m, always.",
    color="tab:purple",
)


def test_a_registered_controller_kind_runs_reports_and_is_listed(monkeypatch, scenario):
    # The registry line is the only change: compare's --help lists the kind,
    # a comparison runs it, and the report has its own line and no other kind's.
    monkeypatch.setitem(KINDS, "hold", _HOLD)
    # argparse wraps and indents the help: compare with every run of whitespace made one space.
    assert "hold: holds a constant torque" in " ".join(compare_parser().format_help().split())
    comparison = run_comparison(scenario=dataclasses.replace(scenario, duration=0.2, controllers=["hold"]))
    tr = comparison.trajectories["hold"]
    np.testing.assert_array_equal(tr.u, np.full(20, 0.5))
    report = format_report(comparison)
    assert "  hold: u = 0.5 N*m, always." in report
    assert "  lqr:" not in report and "  mpc:" not in report
    assert controllers.style_of("hold", 0)["color"] == "tab:purple"


def test_report_lists_only_the_controllers_that_ran(scenario):
    report = format_report(
        run_comparison(scenario=dataclasses.replace(scenario, duration=0.1, controllers=["passive"]))
    )
    assert "  passive: u = 0." in report
    assert "  lqr:" not in report and "  mpc:" not in report and "mpc_paper" not in report


def test_two_instances_of_one_kind_run_side_by_side_with_their_own_horizons(scenario, design):
    # At 3 N*m from the paper's x0 a 10-step plan (0.1 s) leaves the limit
    # later than the 200-step one, so the two runs part (measured: by up to
    # 2.3 N*m, at 40 of 100 steps). At the step where they differ most, each
    # instance's torque is its own horizon's reference solve from its own
    # logged state (1e-6 N*m, the project's exactness bound).
    text = (
        "{controllers: [mpc, mpc_n10], torque_limit: 3.0, duration: 1.0, "
        "controller_configs: {mpc_n10: !MpcConfig {horizon: 10}}}"
    )
    comparison = run_comparison(scenario=merge_yaml(scenario, text))
    long, short = comparison.trajectories["mpc"], comparison.trajectories["mpc_n10"]
    k = int(np.argmax(np.abs(long.u - short.u)))
    assert abs(long.u[k] - short.u[k]) > 0.1
    limited = dataclasses.replace(design, torque_limit=3.0)
    assert abs(long.u[k] - ReferenceMpcProblem(design=limited, horizon=200).solve(long.x[k])[0]) <= 1e-6
    assert abs(short.u[k] - ReferenceMpcProblem(design=limited, horizon=10).solve(short.x[k])[0]) <= 1e-6
    assert controllers.style_of("mpc_n10", 1)["color"] != controllers.style_of("mpc", 0)["color"]


def test_every_kind_config_round_trips_through_yaml_with_its_tag(scenario):
    # Each kind's config, written with the scenario and read back, is equal:
    # the YAML tag names the kind (a config module must keep its annotations
    # real types for Drake's typed YAML loader).
    configs = {f"{name}_x": kind.config() for name, kind in KINDS.items()}
    sc = validate(dataclasses.replace(scenario, controllers=list(configs), controller_configs=configs))
    again = validate(merge_yaml(scenario, dump_scenario(sc)))
    assert again.controller_configs == sc.controller_configs
    assert {n: type(c) for n, c in again.controller_configs.items()} == {f"{n}_x": k.config for n, k in KINDS.items()}


def test_no_flag_default_overwrites_the_scenario():
    parser = OneLineParser(prog="t")
    add_scenario_arguments(parser)
    sc = scenario_from_args(parser.parse_args(["--scenario", "push"]))
    assert sc == validate(load_scenario("push"))
    # The benchmark runs the push scenario at its own 4 N*m motor, and at the
    # scenario's horizon, unless told otherwise.
    scenario, horizon = bench_scenario(build_parser().parse_args(["--scenario", "push"]))
    assert scenario.torque_limit == 4.0 and horizon == 200
    scenario, horizon = bench_scenario(build_parser().parse_args(["--scenario", "push", "--torque-limit", "2.5"]))
    assert scenario.torque_limit == 2.5


class _Tachometer(LoopFeature):
    """A test feature: logs the true joint speeds under its own CSV column names."""

    fields = ()

    def wire(self, bus, scenario) -> None:
        from pydrake.systems.primitives import MatrixGain

        gain = bus.add("tachometer", MatrixGain(np.array([[0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]])))
        bus.builder.Connect(bus.state, gain.get_input_port())
        bus.signals.append(Signal("speeds", gain.get_output_port(), ("w1", "w2")))


def test_a_feature_in_the_list_wires_itself_and_names_its_csv_columns(monkeypatch, scenario, tmp_path):
    monkeypatch.setattr(closed_loop, "FEATURES", (*closed_loop.FEATURES, _Tachometer()))
    sc, _, built_controllers = prepare(dataclasses.replace(scenario, duration=0.2, controllers=["lqr"]))
    tr = run(build(scenario=sc, controller=built_controllers["lqr"]))
    np.testing.assert_array_equal(tr.signals["speeds"], tr.x[:, [1, 3]])
    write_csv(tmp_path / "lqr.csv", tr)
    logged = read_csv(tmp_path / "lqr.csv")
    assert list(logged) == ["t", "q1", "q1dot", "q2", "q2dot", "u", "w1", "w2"]
    np.testing.assert_array_equal(logged["w2"], tr.x[:, 3])


def test_the_mpc_warm_start_is_discrete_state_of_its_context(scenario, design):
    # A fresh Context starts cold (no step held at the limit); one update from
    # the paper's x0 at 3 N*m writes the optimal working set (measured: steps
    # 0-4 at +3 N*m, 27-46 at -3 N*m) into the updated state.
    sc, design, built_controllers = prepare(dataclasses.replace(scenario, torque_limit=3.0, controllers=["mpc"]))
    controller = built_controllers["mpc"]
    context = controller.CreateDefaultContext()
    working = context.num_discrete_state_groups() - 1  # declared after the base's u, solve_time, fallback
    assert np.count_nonzero(context.get_discrete_state(working).get_value()) == 0
    controller.get_input_port().FixValue(context, sc.x0_array)
    updated = controller.EvalUniquePeriodicDiscreteUpdate(context).get_vector(working).get_value()
    held = np.flatnonzero(updated)
    assert held.size > 10 and set(updated[held]) == {-1.0, 1.0}
    _, working_set, _ = controller.problem.solve(sc.x0_array)  # the same solve, outside the system
    np.testing.assert_array_equal(updated, working_set)
    assert np.count_nonzero(context.get_discrete_state(working).get_value()) == 0  # the input Context is untouched


def test_one_built_diagram_runs_other_seeds_starts_and_plants_as_a_new_build_would():
    # The per-run values (x0, seed, the filter's initial estimate, model error)
    # are set in each run's fresh Context: a diagram built once for one of them
    # gives, for another, the logs a diagram built for that one gives.
    base = validate(merge_yaml(load_scenario("encoders"), "{duration: 0.3, controllers: [mpc], torque_limit: 3.0}"))
    other = validate(
        merge_yaml(
            base,
            "{seed: 7, x0: [0.01, 0.0, -0.02, 0.1], estimator: {initial_estimate: [0.01, 0, -0.02, 0]}, "
            "model_error: {mass_scale: [1.0, 1.1]}}",
        )
    )
    _, design, controllers = prepare(base)
    reused = run(build(scenario=base, controller=controllers["mpc"]), scenario=other)
    _, _, fresh_controllers = prepare(other)
    fresh = run(build(scenario=other, controller=fresh_controllers["mpc"]))
    assert_same_logs(reused, fresh)
    with pytest.raises(ValueError, match="per-run"):
        run(build(scenario=base, controller=prepare(base)[2]["mpc"]), scenario=dataclasses.replace(other, dt=0.02))
