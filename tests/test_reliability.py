"""No request hangs or crashes a tool, a failed run never touches an earlier result, signals end cleanly.

Table-driven, as real subprocesses: each bad request must end with exit
status 2 and exactly one stderr line, no traceback, within a time limit (a
hang fails the test instead of stalling CI), under a 3 GiB address-space cap
(a request that would build a huge matrix fails instead of swapping), and an
earlier good result in --out must survive byte for byte.
"""

import os
import resource
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

pytestmark = pytest.mark.slow

#: Seconds a refused request may take: the pydrake import (~1-2 s on a busy
#: machine) plus validation; none of these may start a simulation.
REFUSE_WITHIN_S = 60
MEMORY_CAP_BYTES = 3 * 1024**3


def _cap_memory():
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_CAP_BYTES, MEMORY_CAP_BYTES))


def _cap_memory_and_hear_sigint():
    # A shell starts background jobs with SIGINT ignored, and an ignored signal stays
    # ignored across exec (Python then installs no KeyboardInterrupt handler): restore
    # the default so that the child hears the Ctrl-C this test sends wherever pytest runs.
    _cap_memory()
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _tool(name: str, *args, timeout=REFUSE_WITHIN_S, env=None, **kwargs) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", f"acrobot_drake.{name}", *args],
        capture_output=True,
        text=True,
        timeout=timeout,
        preexec_fn=_cap_memory,
        env={**os.environ, **(env or {})},
        stdin=subprocess.DEVNULL,
        **kwargs,
    )


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.fixture(scope="module")
def earlier(tmp_path_factory) -> Path:
    """A good, short compare result (lqr, 0.2 s, no plots)."""
    out = tmp_path_factory.mktemp("earlier") / "out"
    result = _tool("compare", "--controllers", "lqr", "--duration", "0.2", "--no-plots", "--out", str(out))
    assert result.returncode == 0, result.stderr
    return out


ENCODERS_NO_PROCESS_NOISE = "{estimator: {process_noise_std: [0, 0, 0, 0]}}"
HUGE_Q = "{Q: [[1.0e+300, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}"

#: case -> (tool, arguments, a fragment the one stderr line must contain).
REFUSED = {
    "dt 1e-9 (5e8 steps)": ("compare", ["--dt", "1e-9"], "steps"),
    "duration 1e9": ("compare", ["--duration", "1e9"], "steps"),
    "integrator accuracy 1e-300": ("compare", ["--scenario-text", "{integrator_accuracy: 1.0e-300}"], "integrator"),
    "horizon 10000": ("compare", ["--horizon", "10000"], "horizon"),
    "horizon 1000000": ("compare", ["--horizon", "1000000"], "horizon"),
    "bench dt 1e-9": ("bench", ["--dt", "1e-9"], "steps"),
    "paper_weights horizon 20000": ("paper_weights", ["--horizon", "20000"], "memory"),
    "animation fps 1e9": ("compare", ["--animation", "{tmp}/a.gif", "--animation-fps", "1e9"], "frames"),
    "all-zero process noise": (
        "compare",
        ["--scenario", "encoders", "--scenario-text", ENCODERS_NO_PROCESS_NOISE],
        "process_noise_std",
    ),
    "Q entries 1e300": ("compare", ["--scenario-text", HUGE_Q], "Q"),
    "x0 q1dot 150": ("compare", ["--x0", "0", "150", "0", "0"], "q1dot"),
    "x0 q1dot 1e300": ("compare", ["--x0", "0", "1e300", "0", "0"], "q1dot"),
    "x0 q1 1e300": ("compare", ["--x0", "1e300", "0", "0", "0"], "q1"),
    "torque limit -inf": ("compare", ["--torque-limit", "-inf"], "-inf"),
    "controllers as a string": ("compare", ["--scenario-text", "controllers: lqr"], "controllers must be a list"),
    "Q as a number": ("compare", ["--scenario-text", "Q: 5"], "Q must be a list"),
    "duplicate YAML keys": ("compare", ["--scenario-text", "{dt: 0.01, dt: 0.02}"], "twice"),
    "empty scenario file": ("compare", ["--scenario", "{tmp}/empty.yaml"], "empty"),
    "out is empty": ("compare", ["--out", ""], "--out"),
    "html at an existing folder": ("compare", ["--html", "{tmp}"], "folder"),
    "bench torque limit inf": ("bench", ["--torque-limit", "inf"], "no torque limit"),
    "bench out is a file": ("bench", ["--out", "{tmp}/empty.yaml"], "is a file"),
    "table scenarios empty": ("scenarios_table", ["--scenarios", ""], "names no scenario"),
    "table scenarios twice": ("scenarios_table", ["--scenarios", "paper,paper"], "more than once"),
    "paper_weights bad option": ("paper_weights", ["--horizon", "abc"], "--horizon"),
}


@pytest.mark.parametrize("case", list(REFUSED))
def test_a_bad_request_is_refused_in_one_line_and_leaves_the_earlier_result(case, earlier, tmp_path):
    tool, args, fragment = REFUSED[case]
    (tmp_path / "empty.yaml").write_text("")
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    if tool == "compare" and "--out" not in args:
        args += ["--out", str(earlier)]
    before = _snapshot(earlier)
    start = time.monotonic()
    result = _tool(tool, *args)
    lines = result.stderr.strip().splitlines()
    assert result.returncode == 2, (case, result.returncode, result.stderr[-2000:])
    assert len(lines) == 1 and "Traceback" not in result.stderr, result.stderr[-2000:]
    assert fragment in lines[0], lines[0]
    assert time.monotonic() - start < REFUSE_WITHIN_S
    assert _snapshot(earlier) == before
    assert sorted(p.name for p in earlier.parent.iterdir()) == ["out"]  # no staging debris


def test_a_negative_number_is_a_value(tmp_path):
    out = tmp_path / "out"
    result = _tool(
        "compare",
        "--controllers",
        "lqr",
        "--duration",
        "0.1",
        "--no-plots",
        "--x0",
        "-1e-3",
        "0",
        "0",
        "0",
        "--out",
        str(out),
    )
    assert result.returncode == 0, result.stderr
    first = (out / "lqr.csv").read_text().splitlines()[1].split(",")
    assert float(first[1]) == -1e-3


def test_a_rerun_with_fewer_controllers_leaves_only_its_own_files(tmp_path):
    out = tmp_path / "out"
    assert _tool("compare", "--duration", "0.1", "--controllers", "lqr,passive", "--out", str(out)).returncode == 0
    assert (out / "passive.csv").exists() and (out / "u.png").exists()
    assert (
        _tool("compare", "--duration", "0.1", "--controllers", "lqr", "--no-plots", "--out", str(out)).returncode == 0
    )
    assert sorted(p.name for p in out.iterdir()) == ["lqr.csv", "metrics.json", "scenario.yaml"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["out"]


def test_a_folder_of_other_files_is_never_replaced(tmp_path):
    precious = tmp_path / "mine"
    precious.mkdir()
    (precious / "notes.txt").write_text("keep me")
    result = _tool("compare", "--duration", "0.1", "--controllers", "lqr", "--out", str(precious))
    assert result.returncode == 2 and "folder of other files" in result.stderr
    assert (precious / "notes.txt").read_text() == "keep me" and len(list(precious.iterdir())) == 1


@pytest.mark.parametrize("signum, status", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_mid_run_exits_with_one_line_and_leaves_the_earlier_result(signum, status, earlier):
    # The signal is sent by PID to the child this test started, once it is
    # simulating (its first progress line), so the run is really interrupted.
    before = _snapshot(earlier)
    child = subprocess.Popen(
        [sys.executable, "-m", "acrobot_drake.compare", "--duration", "30", "--out", str(earlier)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
        text=True,
        preexec_fn=_cap_memory_and_hear_sigint,
    )
    try:
        line = child.stderr.readline()
        assert line.startswith("running"), line
        child.send_signal(signum)
        _, err = child.communicate(timeout=60)
    finally:
        child.kill()
    assert child.returncode == status, err
    lines = err.strip().splitlines()
    assert "Traceback" not in err and "nothing half-written" in lines[-1], err
    assert [line for line in lines if not line.startswith("  ")][-1] == lines[-1]  # one line beside the progress
    assert _snapshot(earlier) == before
    assert sorted(p.name for p in earlier.parent.iterdir()) == ["out"]


def test_a_closed_stdout_ends_quietly(tmp_path):
    # `compare | head -1`: the reader is gone before the report is written (closing
    # the pipe at once makes the test deterministic; head closes it after a line).
    child = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "acrobot_drake.compare",
            "--controllers",
            "lqr",
            "--duration",
            "0.1",
            "--no-plots",
            "--out",
            str(tmp_path / "o"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        stdin=subprocess.DEVNULL,
    )
    child.stdout.close()
    err = child.stderr.read().decode()
    child.wait(timeout=60)
    assert child.returncode == 141 and "Traceback" not in err, err
    assert (tmp_path / "o" / "lqr.csv").exists()  # the results were written before the report


def test_an_ascii_terminal_gets_an_escaped_table(tmp_path):
    result = _tool(
        "scenarios_table",
        "--scenarios",
        "paper",
        "--no-plots",
        "--out",
        str(tmp_path / "t"),
        timeout=300,
        env={"PYTHONIOENCODING": "ascii"},
    )
    assert result.returncode == 0, result.stderr[-2000:]
    assert "\\u" in result.stdout and "| `paper` | `lqr` |" in result.stdout


def test_late_encoders_start_from_the_stated_estimate(tmp_path):
    # With one-sample-late encoders no reading exists at t_0: the estimate used
    # there is the scenario's initial estimate exactly, not one corrected by a
    # reading of 0.
    from acrobot_drake.comparison import run_comparison
    from acrobot_drake.scenario import load_scenario, merge_yaml

    sc = merge_yaml(load_scenario("encoders"), "{duration: 0.1, controllers: [lqr], sensors: {delay_steps: 1}}")
    tr = run_comparison(scenario=sc).trajectories["lqr"]
    np.testing.assert_array_equal(tr.x_hat[0], np.asarray(sc.estimator.initial_estimate))


def test_a_run_shorter_than_the_success_window_has_no_verdict():
    from acrobot_drake.comparison import run_comparison
    from acrobot_drake.scenario import Scenario, merge_yaml

    comparison = run_comparison(scenario=merge_yaml(Scenario(), "{duration: 0.5, controllers: [passive]}"))
    assert comparison.metrics["passive"]["success"] is None
