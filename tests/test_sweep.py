"""The sweep engine: rows equal separate simulate() runs; results do
not depend on workers, chunking, a real Dask cluster or an interruption; bad
specs exit 2 with one line and write nothing.

Tiny specs and short runs keep this file under a minute; "balanced" needs the
last second of a run within 0.1 rad, so runs of 1.2 s label states near
upright balanced and the others fell.
"""

import contextlib
import dataclasses
import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from acrobot_drake.controllers import make_controller
from acrobot_drake.design import design_for
from acrobot_drake.loop import simulate
from acrobot_drake.results.metrics import balanced, compute_metrics
from acrobot_drake.scenario import load_scenario, validate
from acrobot_drake.sweep import cli
from acrobot_drake.sweep.adapter import TIMING_COLUMNS
from acrobot_drake.sweep.engine import chunk_files, run_sweep
from acrobot_drake.sweep.figures import ellipse_slice
from acrobot_drake.sweep.spec import GridSlice, RaySet, RobustnessAxis, SweepSpec, dump_spec, load_spec
from acrobot_drake.sweep.summary import wilson

ROOT = Path(__file__).resolve().parents[1]


def tiny_spec() -> SweepSpec:
    """6 grid runs + one 3-step bisection + 2 seeded-noise runs (base with encoders and Kalman filter)."""
    return SweepSpec(
        name="tiny",
        base="encoders",
        duration=1.2,
        controllers=["lqr"],
        torque_limits=[3.0],
        grids=[GridSlice(axes=["q1", "q2"], min=[-0.04, -0.05], max=[0.04, 0.05], num=[3, 2], shear=-1.0)],
        rays=[RaySet(directions=[[1.0, 0.0, -2.3, 0.0]], max_radius=0.4, bisection_steps=3)],
        robustness=[RobustnessAxis(field="seed", values=[1, 7], x0=[[0.01, 0.0, -0.02, 0.0]])],
    )


def comparable(table) -> dict:
    """The table's deterministic columns (the timing columns are wall-clock measurements)."""
    return {name: table.column(name).to_pylist() for name in table.column_names if name not in TIMING_COLUMNS}


def assert_same_table(a, b) -> None:
    ca, cb = comparable(a), comparable(b)
    assert list(ca) == list(cb)
    for name in ca:
        # Bit-identical: NaN == NaN here by comparing the float64 bit patterns.
        if a.column(name).type == "double":
            np.testing.assert_array_equal(
                np.asarray(ca[name], dtype=float).view(np.int64), np.asarray(cb[name], dtype=float).view(np.int64), name
            )
        else:
            assert ca[name] == cb[name], name


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The tiny spec run in this process (no Dask)."""
    out = tmp_path_factory.mktemp("reference")
    result = run_sweep(tiny_spec(), out, workers=0, log=None)
    assert result.complete
    return result.table


@pytest.mark.slow
def test_rows_equal_separate_simulate_runs():
    """Each row's label, final state and cost equal a separate simulate() of the same scenario
    (built here from the row's inputs, the way compare builds it), for lqr and mpc."""
    # One state on the band (both balance), one off it (both fall; a fallen MPC run is slow today).
    states = [[0.01, 0.0, -0.023, 0.0], [0.05, 0.0, 0.05, 0.0]]
    spec = SweepSpec(
        name="pairs",
        base="torque-limited",
        duration=2.0,
        controllers=["lqr", "mpc"],
        torque_limits=[3.0],
        grids=[],
        robustness=[RobustnessAxis(field="computation_delay", values=[0], x0=states)],
        stop_inside_proven_sets=False,  # stopping inside them: test_stopping_inside_proven_sets_changes_no_label
    )
    import tempfile

    with tempfile.TemporaryDirectory() as out:
        table = run_sweep(spec, out, workers=0, log=None).table
    rows = table.to_pylist()
    assert len(rows) == 4
    labels = set()
    for row in rows:
        x0 = [row[f"x0_{n}"] for n in ("q1", "q1dot", "q2", "q2dot")]
        base = load_scenario("torque-limited")
        base.x0, base.duration, base.controllers = x0, 2.0, [row["controller"]]
        base.torque_limit = row["torque_limit"]
        # The run as compare runs it (to its end), and with the sweep's early stop.
        full = validate(base)
        early = validate(
            dataclasses.replace(full, early_stop=dataclasses.replace(full.early_stop, enabled=True, lost_angle=1.0))
        )
        design = design_for(base)
        whole = simulate(scenario=full, controller=make_controller(row["controller"], design=design, scenario=full))
        assert row["balanced"] == balanced(whole, dt=base.dt)  # early stopping changes no label
        trajectory = simulate(
            scenario=early, controller=make_controller(row["controller"], design=design, scenario=early)
        )
        metrics = compute_metrics(
            trajectory, Q=design.Q, R=float(design.R[0, 0]), dt=base.dt, solves=False, torque_limit=3.0
        )
        assert row["balanced"] == metrics["success"]
        labels.add(row["outcome"])
        # The same deterministic computation: bit for bit.
        assert [row[f"xf_{n}"] for n in ("q1", "q1dot", "q2", "q2dot")] == trajectory.x_final.tolist()
        # Same terms, einsum in both; 1e-12 relative allows a different summation order.
        assert row["cost"] == pytest.approx(metrics["cost"], rel=1e-12)
        assert row["max_abs_u"] == metrics["max_abs_u"]
        assert row["fallbacks"] == metrics["fallbacks"]
    assert labels == {"balanced", "fell"}  # the spec reaches both labels, so the check can fail


@pytest.mark.slow
def test_stopping_inside_proven_sets_changes_no_label(tmp_path):
    # The same grid with and without the balanced stop inside each kind's
    # proven set (the SOS certificate for lqr, and for mpc by its argument):
    # every label equal, and the stop saves time (measured: most balanced runs
    # stop in their first steps, the band's cells start inside the set).
    spec = SweepSpec(
        name="proven",
        base="torque-limited",
        duration=3.0,
        controllers=["lqr", "mpc"],
        grids=[GridSlice(min=[-0.15, -0.06], max=[0.15, 0.06], num=[5, 3])],
    )
    with_stop = run_sweep(spec, tmp_path / "a", workers=0, log=None).table.to_pylist()
    without = dataclasses.replace(spec, stop_inside_proven_sets=False)
    plain = run_sweep(without, tmp_path / "b", workers=0, log=None).table.to_pylist()
    assert [r["outcome"] for r in with_stop] == [r["outcome"] for r in plain]
    stopped = [r for r in with_stop if r["stop_reason"] == "inside the proven invariant set"]
    assert stopped and {r["outcome"] for r in stopped} == {"balanced"}
    assert {r["outcome"] for r in plain} == {"balanced", "fell"}  # both labels occur, so the check can fail
    assert sum(r["steps"] for r in with_stop) < 0.8 * sum(r["steps"] for r in plain)


@pytest.mark.slow
def test_bisection_follows_its_rule(reference):
    """A bisection ray's radii are (lo + hi) / 2 with lo raised on success, hi lowered on failure."""
    rows = [r for r in reference.to_pylist() if r["section"] == "ray"]
    assert [r["step"] for r in rows] == [0, 1, 2]
    lo, hi = 0.0, 0.4
    direction = np.array([1.0, 0.0, -2.3, 0.0]) / np.linalg.norm([1.0, 0.0, -2.3, 0.0])
    for r in rows:
        assert r["radius"] == 0.5 * (lo + hi)
        np.testing.assert_allclose([r["x0_q1"], r["x0_q2"]], r["radius"] * direction[[0, 2]], rtol=1e-15)
        lo, hi = (r["radius"], hi) if r["balanced"] else (lo, r["radius"])


@pytest.mark.slow
def test_identical_for_workers_and_chunk_sizes(reference, tmp_path):
    """1 and 2 Dask worker processes, chunks of 2 and 5 runs: the same table as in-process."""
    one = run_sweep(tiny_spec(), tmp_path / "one", workers=1, chunk_runs=2, log=None)
    two = run_sweep(tiny_spec(), tmp_path / "two", workers=2, chunk_runs=5, log=None)
    assert len(chunk_files(tmp_path / "one")) > len(chunk_files(tmp_path / "two")) > 1
    assert_same_table(one.table, reference)
    assert_same_table(two.table, reference)
    assert_same_table(pq.read_table(tmp_path / "two" / "runs.parquet"), reference)
    # The seeded noise differs between the two seeds (else the robustness check would be vacuous).
    seeds = [r for r in reference.to_pylist() if r["section"] == "robustness"]
    assert seeds[0]["xf_q1"] != seeds[1]["xf_q1"]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _stop(process: subprocess.Popen) -> None:
    if process.poll() is None:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait(timeout=10)


@pytest.mark.slow
def test_real_dask_scheduler_and_two_workers(reference, tmp_path):
    """`dask scheduler` and two `dask worker` processes on 127.0.0.1 give the local table."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    dask = [sys.executable, "-m", "distributed.cli.dask_scheduler"]
    processes = []
    try:
        processes.append(
            subprocess.Popen(
                [*dask, "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                env=env,
                stdout=subprocess.DEVNULL,
                stderr=subprocess.DEVNULL,
            )
        )
        for _ in range(2):
            worker = [sys.executable, "-m", "distributed.cli.dask_worker", address, "--nthreads", "1"]
            worker += ["--host", "127.0.0.1", "--no-dashboard", "--no-nanny"]
            processes.append(subprocess.Popen(worker, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        with Client(address, timeout=30) as client:
            client.wait_for_workers(2, timeout=60)
            assert len(client.scheduler_info()["workers"]) == 2
        result = run_sweep(tiny_spec(), tmp_path / "cluster", scheduler=address, chunk_runs=3, log=None)
        assert_same_table(result.table, reference)
    finally:
        for process in reversed(processes):
            _stop(process)


@pytest.mark.slow
def test_stopped_sweep_resumes_to_the_same_table(reference, tmp_path):
    """Stopped after one chunk, then resumed with another chunk size: the same table."""
    out = tmp_path / "stopped"
    first = run_sweep(tiny_spec(), out, workers=0, chunk_runs=4, max_chunks=1, log=None)
    assert not first.complete and len(chunk_files(out)) == 1 and not (out / "runs.parquet").exists()
    second = run_sweep(tiny_spec(), out, workers=0, chunk_runs=2, resume=True, log=None)
    assert second.complete
    assert second.runs_done_now == second.runs_total - first.runs_done_now  # only the missing work ran
    assert_same_table(second.table, reference)


@pytest.mark.slow
def test_killed_sweep_resumes_to_the_same_table(reference, tmp_path):
    """The CLI killed (SIGKILL) after its first chunk file appears, then `--resume`: the same table."""
    out = tmp_path / "killed"
    spec_file = tmp_path / "tiny.yaml"
    spec_file.write_text(dump_spec(tiny_spec()))
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    command = [sys.executable, "-m", "acrobot_drake.sweep", "--spec", str(spec_file), "--out", str(out)]
    command += ["--workers", "0", "--chunk-runs", "1"]
    process = subprocess.Popen(command, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.monotonic() + 60
        while not chunk_files(out) and time.monotonic() < deadline and process.poll() is None:
            time.sleep(0.02)
        process.send_signal(signal.SIGKILL)
    finally:
        with contextlib.suppress(Exception):
            process.wait(timeout=10)
    done = len(chunk_files(out))
    assert 1 <= done < 9  # killed part-way (9 items, one chunk each)
    resumed = run_sweep(tiny_spec(), out, workers=0, chunk_runs=3, resume=True, log=None)
    assert_same_table(resumed.table, reference)


@pytest.mark.parametrize(
    ("args", "names"),
    [
        (["--torque-limits", "3,-1"], "torque_limits[1]"),
        (["--grid", "q3=0:1:5"], "q3"),
        (["--controllers", "lqr,pid"], "'pid'"),
        (["--spec", "BAD"], "unknown"),
    ],
)
def test_bad_spec_exits_2_with_one_line_and_writes_nothing(args, names, tmp_path, capsys):
    bad = tmp_path / "bad.yaml"
    bad.write_text("name: x\ngrids: [{axes: [q1, q2], nun: [3, 3]}]\n")
    args = [str(bad) if a == "BAD" else a for a in args]
    out = tmp_path / "out"
    assert cli.main([*args, "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and names in err[0], err
    assert not out.exists()


@pytest.mark.slow
def test_bad_spec_from_the_command_line_process(tmp_path):
    """The installed entry point itself: exit status 2 and one line."""
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(ROOT) + os.pathsep + os.environ.get("PYTHONPATH", "")}
    done = subprocess.run(
        [sys.executable, "-m", "acrobot_drake.sweep", "--duration", "-1", "--out", str(out)],
        env=env,
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert done.returncode == 2
    assert len(done.stderr.strip().splitlines()) == 1 and "duration" in done.stderr
    assert not out.exists()


def test_spec_round_trips_and_rejects_unknown_keys(tmp_path):
    path = tmp_path / "s.yaml"
    path.write_text(dump_spec(tiny_spec()))
    assert load_spec(path) == tiny_spec()


def test_wilson_interval_holds_its_share_at_the_ends():
    # k = 0 and k = n: the share is the bound itself, not 3e-17 inside it.
    assert wilson(0, 9)[0] == 0.0 and wilson(9, 9)[1] == 1.0
    low, high = wilson(0, 9)
    assert low <= 0.0 <= high and 0.29 < high < 0.31  # 0.2991: the 95% upper bound for 0 of 9


def test_wilson_interval_reference_values():
    """Wilson 95% score intervals: 0/10 -> [0, 0.2775], 5/10 -> [0.2366, 0.7634] (published tables, 4 digits)."""
    assert wilson(0, 10) == pytest.approx((0.0, 0.27753), abs=5e-5)
    assert wilson(5, 10) == pytest.approx((0.23659, 0.76341), abs=5e-5)
    assert wilson(0, 0) == (0.0, 1.0)


def test_ellipse_slice_lies_on_the_level_set():
    """Each boundary point, put back into 4-D on the slice, has x^T P x = rho (also off-centre slices)."""
    rng = np.random.default_rng(3)
    M = rng.normal(size=(4, 4))
    P = M @ M.T + 4 * np.eye(4)
    grid = GridSlice(axes=["q1", "q2"], at=[0.0, 0.1, 0.0, -0.05])
    boundary = ellipse_slice(P, 2.0, grid)
    x = np.tile(np.asarray(grid.at), (len(boundary), 1))
    x[:, 0], x[:, 2] = boundary[:, 0], boundary[:, 1]
    np.testing.assert_allclose(np.einsum("ki,ij,kj->k", x, P, x), 2.0, rtol=1e-12)
    assert ellipse_slice(P, 1e-6, grid) is None  # the slice misses a tiny ellipsoid


def test_shipped_example_specs_validate():
    """Every example spec loads (typed) and validates, and asks for the runs its comment states."""
    from acrobot_drake.sweep.spec import count_runs, validate_spec, work_items

    folder = ROOT / "acrobot_drake" / "sweep" / "examples"
    runs = {}
    for path in sorted(folder.glob("*.yaml")):
        spec = load_spec(path)
        validate_spec(spec)
        runs[path.stem] = count_runs(work_items(spec))
    # 14 rays x 6 bisection steps x 5 limits x 2 controllers; 5 levels x 9 states x 2; 400 x 2 limits x 2;
    # 14 rays x 10 bisection steps x 2 limits x 2 controllers; 15 starts x 16 gain sets x 3 limits.
    assert runs == {"rays-vs-limit": 840, "noise": 90, "samples-4d": 1600, "rays-oracle": 560, "swingup-gains": 720}


def test_summary_areas_ratios_and_ray_radii_from_a_known_table():
    """A hand-made table: a 3x3 grid where lqr balances 2 cells and mpc those and 1 more,
    and a radius-grid ray that balances, fails, then balances again (a monotonicity violation)."""
    from acrobot_drake.sweep.engine import ROW_SCHEMA
    from acrobot_drake.sweep.summary import summarise

    spec = SweepSpec(
        controllers=["lqr", "mpc"],
        grids=[GridSlice(axes=["q1", "q2"], min=[-0.1, -0.2], max=[0.1, 0.2], num=[3, 3])],
        rays=[RaySet(directions=[[1.0, 0.0, 0.0, 0.0]], method="grid", radii=[0.01, 0.02, 0.03, 0.04])],
    )
    rows = []
    for controller, good in (("lqr", {(1, 1), (0, 2)}), ("mpc", {(1, 1), (0, 2), (2, 0)})):
        for i in range(3):
            for j in range(3):
                ok = (i, j) in good
                rows.append(
                    dict(
                        section="grid",
                        group=0,
                        i=i,
                        j=j,
                        controller=controller,
                        torque_limit=3.0,
                        balanced=ok,
                        outcome="balanced" if ok else "fell",
                        item=len(rows),
                        step=0,
                    )
                )
        for j, (radius, ok) in enumerate(zip([0.01, 0.02, 0.03, 0.04], [True, True, False, True], strict=True)):
            rows.append(
                dict(
                    section="ray",
                    group=0,
                    i=0,
                    j=j,
                    controller=controller,
                    torque_limit=3.0,
                    radius=radius,
                    balanced=ok,
                    outcome="balanced" if ok else "fell",
                    item=len(rows),
                    step=0,
                )
            )
    import pyarrow as pa

    summary = summarise(pa.Table.from_pylist(rows, schema=ROW_SCHEMA), spec)
    lqr, mpc = summary["grids"]
    cell = 0.1 * 0.2  # rad^2 per cell
    assert (lqr["balanced"], mpc["balanced"]) == (2, 3)
    assert lqr["area"] == pytest.approx(2 * cell) and mpc["area"] == pytest.approx(3 * cell)
    assert mpc["ratio_to_lqr"] == pytest.approx(1.5)
    assert (mpc["only_this"], mpc["only_lqr"]) == (1, 0)
    assert mpc["area_95"][0] == pytest.approx(wilson(3, 9)[0] * 9 * cell)
    ray = summary["rays"][0]
    assert ray["radius"] == [0.02] and ray["upper"] == [0.03] and ray["monotonicity_violations"] == 1
