"""The docs: links resolve, nothing points outside the repository, the README
is short and starts with the two commands, and generated regions are well-formed.

The tables inside the marked regions are written by ``analysis/docs_tables.py``
from the commands that measure them; here only their shape is checked (no
simulation), except in the slow test, which fills them from a fresh run of the
fast commands and checks that the filler reproduces what it read.
"""

import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "analysis"))

import docs_tables  # noqa: E402

DOCS = docs_tables.doc_files(ROOT)

#: Markdown links and images: [text](target) / ![alt](target).
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def _tracked_text_files() -> list[Path]:
    names = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    files = []
    for name in names:
        path = ROOT / name
        if path.is_file() and b"\0" not in path.read_bytes()[:8192]:
            files.append(path)
    return files


def test_the_docs_exist():
    # The chapters the README links to; a missing one would also fail the link test.
    names = {p.name for p in DOCS}
    assert {"paper.md", "reproduction.md", "benchmark.md", "realistic-loop.md", "visualisation.md"} <= names
    assert "architecture.md" in names


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: str(p.relative_to(ROOT)))
def test_every_link_to_a_file_points_to_a_file_in_the_repository(doc):
    text = doc.read_text()
    targets = [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]  # skip http:, mailto:
    for target in targets:
        path_part = target.split("#", 1)[0]
        if not path_part:
            continue  # an anchor in the same page
        resolved = (doc.parent / path_part).resolve()
        assert resolved.is_relative_to(ROOT), f"{doc.name}: {target} leaves the repository"
        assert resolved.exists(), f"{doc.name}: {target} does not exist"
        if "#" in target and resolved.suffix == ".md":
            anchor = target.split("#", 1)[1]
            assert anchor in _anchors(resolved), f"{doc.name}: no heading for #{anchor} in {path_part}"


def _anchors(markdown: Path) -> set[str]:
    # GitHub's heading ids: lower case, punctuation dropped, spaces to hyphens.
    ids = set()
    for line in markdown.read_text().splitlines():
        if line.startswith("#"):
            title = line.lstrip("#").strip().lower()
            ids.add(re.sub(r"[^\w\- ]", "", title).replace(" ", "-"))
    return ids


def test_no_tracked_text_file_points_outside_the_repository():
    # Files that were beside the repository while it was written are not part
    # of it; no text may send a reader there. This test builds its needles from
    # pieces so that it does not match itself.
    needles = ["../" + "shared", "FINDINGS" + ".md", "PAPER" + ".md"]
    offenders = []
    for path in _tracked_text_files():
        text = path.read_text(errors="replace")
        offenders += [f"{path.relative_to(ROOT)}: {n}" for n in needles if n in text]
    assert not offenders


def test_the_readme_is_short_and_starts_with_the_two_commands():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) <= 200
    # The first commands a reader meets (indented or fenced code) are setup +
    # main job, then setup + tests, exactly.
    commands = [ln.strip() for ln in lines[:20] if ln.startswith("    ") and ln.strip()]
    assert commands[:2] == [
        "python -m pip install -e . && python -m acrobot_drake.compare",
        'python -m pip install -e ".[test]" && python -m pytest',
    ]
    assert '-m "not slow"' in "\n".join(lines[:20])


def test_marked_regions_are_well_formed_and_known():
    seen = []
    for doc in DOCS:
        regions = docs_tables.regions_of(doc.read_text(), where=doc.name)
        for name, begin, end in regions:
            assert end > begin + 1, f"{doc.name}: region {name} is empty (run analysis/docs_tables.py)"
        seen += [name for name, _, _ in regions]
    assert len(seen) == len(set(seen)), "a region is filled in two places"
    assert set(seen) == set(docs_tables.REGIONS), "every table the filler knows is shown somewhere"


@pytest.mark.parametrize(
    "text",
    [
        "<!-- END a -->\n",
        "<!-- BEGIN scenarios_table -->\nx\n",
        "<!-- BEGIN scenarios_table -->\n<!-- BEGIN bench_table -->\n<!-- END bench_table -->\n",
        "<!-- BEGIN no_such_table -->\n<!-- END no_such_table -->\n",
        "text <!-- BEGIN scenarios_table -->\n",
    ],
)
def test_malformed_regions_are_rejected(text):
    with pytest.raises(docs_tables.DocsError):
        docs_tables.regions_of(text)


def test_fill_replaces_only_the_region_body():
    text = "a\n<!-- BEGIN bench_table -->\nold\nold\n<!-- END bench_table -->\nb\n"
    new = docs_tables.fill(text, {"bench_table": "| x |\n|---|"})
    assert new == "a\n<!-- BEGIN bench_table -->\n| x |\n|---|\n<!-- END bench_table -->\nb\n"
    assert docs_tables.fill(new, {"bench_table": "| x |\n|---|"}) == new  # idempotent


def test_key_figures_are_rows_of_the_scenario_table(tmp_path):
    # The README's excerpt copies cells verbatim from the scenario table.
    (tmp_path / "scenarios").mkdir()
    header = (
        "| scenario | controller | balanced | max \\|u\\| (N·m) | at limit (%) | cost Σ xᵀQx + R u² | ‖x(T)‖ |\n"
        "|---|---|---|---|---|---|---|\n"
    )
    rows = "".join(
        f"| `{s}` | `lqr` | yes | {i}.5 | 0.{i} | {i}00 | 1e-3 |\n"
        for i, s in enumerate(["paper", "push", "realistic", "torque-limited", "encoders"])
    )
    (tmp_path / "scenarios" / "table.md").write_text("Intro.\n\n" + header + rows)
    out = docs_tables.key_figures(tmp_path).splitlines()
    assert out[2:] == [
        "| `paper` | `lqr` | yes | 0.5 | 0.0 | 000 |",
        "| `torque-limited` | `lqr` | yes | 3.5 | 0.3 | 300 |",
        "| `push` | `lqr` | yes | 1.5 | 0.1 | 100 |",
        "| `realistic` | `lqr` | yes | 2.5 | 0.2 | 200 |",
    ]


@pytest.mark.slow
def test_the_reproduction_table_in_the_docs_is_what_the_commands_write(tmp_path):
    # Re-measures the paper run (deterministic: same scenario, same logs bit
    # for bit, so its metrics print the same) and the weight study, and checks
    # that the docs hold exactly their tables.
    env_cmd = [sys.executable, "-m", "acrobot_drake.compare", "--no-plots", "--out", str(tmp_path / "compare")]
    subprocess.run(env_cmd, cwd=ROOT, check=True, capture_output=True)
    weights = subprocess.run(
        [sys.executable, "-m", "acrobot_drake.paper_weights"], cwd=ROOT, check=True, capture_output=True, text=True
    )
    (tmp_path / "paper_weights.md").write_text(weights.stdout)
    text = (ROOT / "docs" / "reproduction.md").read_text()
    regions = {name: (b, e) for name, b, e in docs_tables.regions_of(text)}
    lines = text.splitlines()
    for name in ("reproduction_table", "paper_weights_table"):
        begin, end = regions[name]
        assert "\n".join(lines[begin + 1 : end]) == docs_tables.REGIONS[name].read(tmp_path)


def _example(heading: str) -> dict:
    """Executes the first ```python block under ``## heading`` of docs/architecture.md; its namespace."""
    text = (ROOT / "docs" / "architecture.md").read_text()
    section = text.split(f"## {heading}\n", 1)[1].split("\n## ", 1)[0]
    code = section.split("```python\n", 1)[1].split("```", 1)[0]
    namespace = {"__name__": f"docs_example_{heading.replace(' ', '_')}"}
    exec(compile(code, f"docs/architecture.md ({heading})", "exec"), namespace)
    return namespace


def test_the_how_to_add_a_controller_example_runs_as_described(monkeypatch):
    # The registry line is the only change the docs ask for: with it, the
    # example kind runs in a comparison and its torque obeys its own law and
    # rate limit (an independent recomputation from the logged states).
    import dataclasses

    import numpy as np

    from acrobot_drake.comparison import run_comparison
    from acrobot_drake.controllers import KINDS
    from acrobot_drake.results.report import format_report
    from acrobot_drake.scenario import Scenario

    example = _example("How to add a controller")
    kind = example["KIND"]
    monkeypatch.setitem(KINDS, kind.name, kind)
    # From q2 = 0.2 rad the PD asks for -4 N*m at once: the rate limit binds.
    scenario = dataclasses.replace(Scenario(), x0=[0.0, 0.0, 0.2, 0.0], duration=0.3, controllers=[kind.name])
    comparison = run_comparison(scenario=scenario)
    tr = comparison.trajectories[kind.name]
    config = kind.config()
    previous = 0.0
    for x, u in zip(tr.x, tr.u, strict=True):
        wanted = np.clip(-config.kp * x[2] - config.kd * x[3], previous - config.max_step, previous + config.max_step)
        assert u == pytest.approx(wanted, abs=1e-12)  # same arithmetic on the logged state
        previous = u
    assert tr.u[0] == -config.max_step
    assert "  elbow_pd: u = -20 q2 - 5 q2dot, rate-limited." in format_report(comparison)


def test_the_how_to_add_a_loop_feature_example_runs_as_described(monkeypatch, tmp_path):
    # The three steps of the docs (FEATURES entry, Scenario field, the module)
    # done at run time: the feature validates its field, wires itself when
    # enabled and its CSV columns hold the true joint speeds.
    import dataclasses

    import numpy as np

    import acrobot_drake.loop as loop_package
    from acrobot_drake.checks import ScenarioError
    from acrobot_drake.comparison import prepare
    from acrobot_drake.loop import build, closed_loop, run
    from acrobot_drake.results.logs import read_csv, write_csv
    from acrobot_drake.scenario import Scenario

    example = _example("How to add a loop feature")
    Config, Feature = example["TachometerConfig"], example["Tachometer"]
    features = (*closed_loop.FEATURES, Feature())
    monkeypatch.setattr(closed_loop, "FEATURES", features)
    monkeypatch.setattr(loop_package, "FEATURES", features)
    WithTachometer = dataclasses.make_dataclass(
        "WithTachometer", [("tachometer", Config, dataclasses.field(default_factory=Config))], bases=(Scenario,)
    )
    with pytest.raises(ScenarioError, match="tachometer.enabled"):
        prepare(WithTachometer(tachometer=Config(enabled="yes"), controllers=["lqr"]))
    sc, _, built = prepare(WithTachometer(tachometer=Config(enabled=True), duration=0.2, controllers=["lqr"]))
    tr = run(build(scenario=sc, controller=built["lqr"]))
    np.testing.assert_array_equal(tr.signals["speeds"], tr.x[:, [1, 3]])
    write_csv(tmp_path / "lqr.csv", tr)
    assert list(read_csv(tmp_path / "lqr.csv")) == ["t", "q1", "q1dot", "q2", "q2dot", "u", "w1", "w2"]
    off, _, built = prepare(WithTachometer(duration=0.2, controllers=["lqr"]))
    assert "speeds" not in run(build(scenario=off, controller=built["lqr"])).signals
