"""The NMPC's sweep specs (acrobot_drake/sweep/examples/nmpc/, docs/nmpc.md): each loads typed,
validates (its base scenario and controller instances included) and asks for the runs
docs/nmpc.md's measurements were made with."""

from pathlib import Path

from acrobot_drake.scenario import load_scenario
from acrobot_drake.sweep.spec import count_runs, load_spec, validate_spec, work_items

ROOT = Path(__file__).resolve().parent.parent
FOLDER = ROOT / "acrobot_drake" / "sweep" / "examples" / "nmpc"

#: Runs per spec, as each sweep printed them when it ran (docs/nmpc.md).
RUNS = {
    "nmpc-lost-angle": 189,  # 21 x 9 x 1 controller
    "nmpc-rays": 560,  # 14 rays x 10 bisection steps x 2 limits x 2 controllers
    "nmpc-roa-5nm-wide": 1258,  # 37 x 17 x 2
    "nmpc-roa-delay": 567,  # 21 x 9 x 3
    "nmpc-robustness": 306,  # (2 + 4 values) x 17 starts x 3
    "nmpc-robustness-delay": 68,  # 2 values x 17 starts x 2
    "nmpc-robustness-encoders": 102,  # 2 values x 17 starts x 3
    "nmpc-variants-a": 507,  # 13 x 13 x 3
    "nmpc-variants-b": 715,  # 13 x 11 x 5
}


def test_the_nmpc_specs_validate_and_ask_for_the_runs_measured(monkeypatch):
    monkeypatch.chdir(ROOT)  # their bases are paths from the repository root, as docs/nmpc.md runs them
    runs = {}
    for path in sorted(FOLDER.glob("*.yaml")):
        if path.stem.endswith("-scenario"):
            assert load_scenario(str(path)).controller_configs  # a base: it configures instances
            continue
        spec = load_spec(path)
        validate_spec(spec)
        runs[path.stem] = count_runs(work_items(spec))
    assert runs == RUNS
