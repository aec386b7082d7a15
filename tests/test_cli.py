"""The command line: the files it writes, and its refusal of bad input."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from acrobot_drake.compare import main
from acrobot_drake.results.logs import read_csv
from acrobot_drake.scenario import Scenario, load_scenario


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    """One real subprocess run, as a user would type it (short, for speed)."""
    out = tmp_path_factory.mktemp("cli") / "results"
    proc = subprocess.run(
        [sys.executable, "-m", "acrobot_drake.compare", "--out", str(out), "--duration", "0.3", "--torque-limit", "4"],
        capture_output=True,
        text=True,
        timeout=600,
    )
    return out, proc


@pytest.mark.slow
def test_cli_writes_exactly_the_documented_files(cli_run):
    out, proc = cli_run
    assert proc.returncode == 0, proc.stderr
    expected = {
        "lqr.csv",
        "mpc.csv",
        "mpc_paper.csv",
        "metrics.json",
        "scenario.yaml",
        "q1.png",
        "q1dot.png",
        "q2.png",
        "q2dot.png",
        "u.png",
    }
    assert {p.name for p in out.iterdir()} == expected
    for name in ("q1.png", "u.png"):
        assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_cli_logs_metrics_and_scenario_agree(cli_run):
    out, proc = cli_run
    with (out / "lqr.csv").open() as f:
        assert f.readline().strip() == "t,q1,q1dot,q2,q2dot,u"
    log = read_csv(out / "lqr.csv")
    assert log["t"].size == 30
    np.testing.assert_array_equal([log[k][0] for k in ("q1", "q1dot", "q2", "q2dot")], Scenario().x0)
    assert np.abs(log["u"]).max() == 4.0  # the 4 N*m limit clipped the LQR's 5.5 N*m
    metrics = json.loads((out / "metrics.json").read_text())
    assert set(metrics) == {"lqr", "mpc", "mpc_paper"}
    for name, m in metrics.items():
        assert set(m["settling_time_s"]) == set(m["peak_abs"]) == {"q1", "q1dot", "q2", "q2dot"}
        assert m["peak_abs"]["q1"] == pytest.approx(np.abs(read_csv(out / f"{name}.csv")["q1"]).max(), rel=1e-15)
        assert m["max_abs_u"] <= 4.0
    assert "solve_time_ms" in metrics["mpc"] and "solve_time_ms" not in metrics["lqr"]
    ran = load_scenario(out / "scenario.yaml")
    assert ran.duration == 0.3 and ran.torque_limit == 4.0 and ran.controllers == ["lqr", "mpc", "mpc_paper"]
    assert "mpc_paper" in proc.stdout and "paper MPC" in proc.stdout


def _bad_scenario(tmp_path, text):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    return ["--scenario", str(path)]


BAD_INPUTS = {
    "x0 too short": (["--x0", "0.1", "0", "0"], "--x0"),
    "x0 NaN": (["--x0", "nan", "0", "0", "0"], "nan"),
    "dt zero": (["--dt", "0"], "dt"),
    "dt negative": (["--dt", "-0.01"], "dt"),
    "horizon zero": (["--horizon", "0"], "horizon"),
    "negative torque limit": (["--torque-limit", "-2"], "torque_limit"),
    "unknown controller": (["--controllers", "lqr,pid"], "pid"),
    "Q not PSD": (lambda tmp: _bad_scenario(tmp, "Q: [[1,0,0,0],[0,-1,0,0],[0,0,1,0],[0,0,0,1]]\n"), "semi-definite"),
    "Q blind to the unstable modes": (
        lambda tmp: _bad_scenario(tmp, "Q: [[0,0,0,0],[0,0,0,0],[0,0,0,0],[0,0,0,0]]\n"),
        "not detectable",
    ),
    "R not PD": (lambda tmp: _bad_scenario(tmp, "R: 0.0\n"), "R must be positive definite"),
    "unknown scenario key": (lambda tmp: _bad_scenario(tmp, "torque_limt: 3\n"), "torque_limt"),
    "missing scenario file": (["--scenario", "no_such_file.yaml"], "no_such_file.yaml"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS))
def test_bad_input_exits_2_with_one_line_and_writes_nothing(case, tmp_path, capsys):
    args, fragment = BAD_INPUTS[case]
    if callable(args):
        args = args(tmp_path)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exc:
        sys.exit(main(["--out", str(out), *args]))
    assert exc.value.code == 2
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1, captured.err
    assert fragment in lines[0]
    assert "Traceback" not in captured.err
    assert not out.exists()


@pytest.mark.slow
def test_bad_input_exit_status_from_a_real_process(tmp_path):
    proc = subprocess.run(
        [sys.executable, "-m", "acrobot_drake.compare", "--out", str(tmp_path / "o"), "--dt", "-1"],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "dt" in proc.stderr
    assert not (tmp_path / "o").exists()


def test_help_explains_the_controllers_and_files(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["--help"])
    assert exc.value.code == 0
    text = capsys.readouterr().out
    for word in ("lqr", "mpc_paper", "--torque-limit", "metrics.json", "rad/s"):
        assert word in text


@pytest.mark.slow
def test_analysis_scripts_read_the_results_folder(cli_run):
    # analysis/ reads a results folder only. Facts of the 0.3 s, 4 N*m run: the
    # LQR asks 5.5 N*m at t = 0, so it starts at the +4 N*m limit; the reproduction
    # table quotes the paper's q1 settling times (1 s MPC, 3 s LQR).
    out, _ = cli_run
    root = Path(__file__).resolve().parents[1] / "analysis"
    inspect = subprocess.run(
        [sys.executable, str(root / "inspect_logs.py"), str(out)], capture_output=True, text=True, timeout=300
    )
    assert inspect.returncode == 0, inspect.stderr
    lqr_block = inspect.stdout.split("lqr:")[1]
    assert "at u = +4 N*m: [0.00," in lqr_block
    table = subprocess.run(
        [sys.executable, str(root / "reproduction_table.py"), str(out)], capture_output=True, text=True, timeout=300
    )
    assert table.returncode == 0, table.stderr
    assert "| q1 settling time (s) | 1 | 3 |" in table.stdout


BAD_INPUTS_NEW = {
    "sensors without estimator": ("sensors: {noise_std: 0.01}\n", "estimator.enabled is false"),
    "bad pulse link": ("disturbances: {pulses: [{link: 0, start: 1.0, duration: 0.1, torque: 1.0}]}\n", "link"),
    "pulse off the grid": (
        "disturbances: {pulses: [{link: 1, start: 1.005, duration: 0.1, torque: 1.0}]}\n",
        "periods",
    ),
    "negative mass scale": ("model_error: {mass_scale: [1.0, -1.0]}\n", "mass_scale"),
}


@pytest.mark.parametrize("case", list(BAD_INPUTS_NEW))
def test_bad_new_fields_exit_2_with_one_line_and_write_nothing(case, tmp_path, capsys):
    text, fragment = BAD_INPUTS_NEW[case]
    out = tmp_path / "out"
    assert main(["--out", str(out), *_bad_scenario(tmp_path, text)]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    assert len(lines) == 1 and fragment in lines[0], lines
    assert not out.exists()


def test_list_scenarios_prints_each_shipped_scenario_with_its_description(capsys):
    from acrobot_drake.scenario import named_scenarios

    assert main(["--list-scenarios"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    shipped = named_scenarios()
    assert len(lines) == len(shipped)
    for line, name in zip(lines, sorted(shipped), strict=True):
        assert line.split()[0] == name
        assert line.endswith(load_scenario(name).description)


def test_named_scenario_with_an_estimator_logs_the_estimate(tmp_path, capsys):
    out = tmp_path / "enc"
    code = main(
        ["--scenario", "encoders", "--duration", "0.2", "--controllers", "lqr", "--no-plots", "--out", str(out)]
    )
    assert code == 0
    with (out / "lqr.csv").open() as f:
        assert f.readline().strip() == "t,q1,q1dot,q2,q2dot,u,q1_hat,q1dot_hat,q2_hat,q2dot_hat,y_q1,y_q2"
    log = read_csv(out / "lqr.csv")
    # The readings are logged as read: whole encoder counts (2 pi / 4096 rad
    # each; 1e-9 counts of rounding), within the 1 mrad noise's reach of q.
    counts = log["y_q1"] / (2 * np.pi / 4096)
    assert np.abs(counts - np.round(counts)).max() < 1e-9
    assert np.abs(log["y_q1"] - log["q1"]).max() < 6e-3
    metrics = json.loads((out / "metrics.json").read_text())["lqr"]
    rms = np.sqrt(np.mean((log["q1dot"] - log["q1dot_hat"]) ** 2))
    assert metrics["estimation_rms"]["q1dot"] == pytest.approx(rms, rel=1e-12)
    ran = load_scenario(out / "scenario.yaml")
    assert ran.estimator.enabled and ran.sensors.counts_per_revolution == 4096
    report = capsys.readouterr().out
    assert "RMS q1dot - estimate" in report and "balanced" in report


def test_scenarios_table_rejects_an_unknown_scenario(tmp_path, capsys):
    from acrobot_drake.scenarios_table import main as table_main

    assert table_main(["--scenarios", "paper,nope", "--out", str(tmp_path / "t")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "nope" in err[0]
    assert not (tmp_path / "t").exists()


@pytest.mark.slow
def test_scenarios_table_rows_come_from_the_metrics(paper_runs):
    from acrobot_drake.scenarios_table import format_table

    table = format_table({"paper": paper_runs})
    rows = [line for line in table.splitlines() if line.startswith("| `paper`")]
    assert len(rows) == len(paper_runs.metrics)
    lqr = next(r for r in rows if "`lqr`" in r).split(" | ")
    assert lqr[2] == "yes" and lqr[5] == f"{paper_runs.metrics['lqr']['cost']:.3g}"
