"""The benchmark's figures are facts about the formulations, checked here on a
short run (timing itself is printed by the benchmark, never asserted)."""

import dataclasses
import json

import numpy as np
import pytest

from acrobot_drake.bench import run as bench
from acrobot_drake.bench.peers import make_peers
from acrobot_drake.design import design_for
from acrobot_drake.qp import ReferenceMpcProblem
from acrobot_drake.scenario import Scenario

# Real processes, a browser or the whole benchmark: minutes on a busy machine.
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def short_report():
    # 0.6 s from the paper's x0 at 3 N*m: saturated for the first ~0.5 s of it.
    sc = dataclasses.replace(Scenario(), torque_limit=3.0, duration=0.6, name="short")
    return bench.run_benchmark(
        scenario=sc,
        horizon=60,
        repeats=1,
        sweep=(20, 60),
        sweep_stride=6,
        peers=False,
        closed_loop=True,
        state_sets=4,
        state_set_peers=2,
        log=lambda m: None,
    )


def test_every_drake_formulation_agrees_with_the_reference(short_report):
    rows = {r["name"]: r for r in short_report["formulations"]}
    # The limit must bind at some states (6 of 60 here) for the check to mean anything.
    assert short_report["states_first_input_saturated"] >= 5
    assert short_report["reference_failures"] == 0
    # Closed-loop states never need the active set's safeguard, and the
    # iteration counts cover every state once.
    iterations = short_report["active_set_iterations"]
    assert iterations["safeguard_solves"] == 0
    assert sum(iterations["per_state"].values()) == short_report["states"]
    # The project's formulation and the previous one: every step within the project's 1e-6 N*m bound.
    for name in ("exact (this project)", "active_set (previous default)"):
        fast = rows[name]
        assert fast["successes"] == fast["steps"] == fast["within_tolerance"], name
    # Clarabel at its default tolerances: within 1e-4 N*m (measured ~2e-5 at N = 200).
    for name in ("sparse, built once (Drake baseline)", "naive, rebuilt every step"):
        assert rows[name]["successes"] == rows[name]["steps"]
        assert rows[name]["max_abs_du"] <= 1e-4
    # Saturated LQR is not the MPC: it must differ somewhere under the limit,
    # or the reference comparison would be blind.
    assert rows["saturated LQR (floor)"]["max_abs_du"] > 1e-3
    # Every formulation of the sweep agrees too, at every horizon.
    for row in short_report["sweep"]["results"]["exact (this project)"]:
        assert row["within_tolerance"] == row["steps"], row
    assert all(r["fallbacks"] == 0 for r in short_report["closed_loop"])


def test_state_sets_exact_everywhere_and_peers_agree(short_report):
    # Every state set has its line; the exact solver never falls back, and where the reference
    # certified its plan the first inputs agree to the project's 1e-6 N*m bound. Each set's peers (DAQP always,
    # a dependency; PIQP and ProxQP when installed, else listed as skipped) agree with the exact (certified) u_0
    # wherever they report success, to 1e-4 N*m: their answers are only as close as their tolerances on this
    # badly scaled QP allow (the full benchmark measured up to 1.1e-5 N*m for DAQP on the fallen 2.5 N*m
    # loop, 1.6e-7 for PIQP, 8e-10 for ProxQP); a wrong active set would be off by far more.
    sets = short_report["state_sets"]
    names = [s["name"] for s in sets["sets"]]
    for fragment in ("closed loop 2.5", "closed loop 3", "closed loop 4", "pushed", "box x1", "box x20", "fallen"):
        assert any(fragment in n for n in names), fragment
    peers_seen = set()
    for s in sets["sets"]:
        assert s["fallbacks"] == 0, s["name"]
        assert s["max_error_Nm"] is None or s["max_error_Nm"] <= 1e-6, s["name"]
        for p in s["peers"]:
            peers_seen.add(p["name"])
            assert p["max_from_exact_Nm"] is None or p["max_from_exact_Nm"] <= 1e-4, (s["name"], p["name"])
    assert any("DAQP" in n for n in peers_seen)
    skipped = {p["name"] for p in sets["skipped_peers"]}
    assert len(peers_seen) + len(skipped) == 3
    # The closed loops compare at least some certified references (else "max err" would be vacuous).
    assert sum(s["compared"] for s in sets["sets"] if "closed loop" in s["name"]) >= 50


def test_report_is_json_and_markdown(short_report, tmp_path):
    paths = bench.write_report(short_report, tmp_path)
    assert sorted(p.name for p in paths) == ["bench.json", "bench.md", "horizon_sweep.png"]
    loaded = json.loads((tmp_path / "bench.json").read_text())
    assert loaded["formulations"][0]["max_abs_du"] == short_report["formulations"][0]["max_abs_du"]
    table = (tmp_path / "bench.md").read_text()
    assert all(r["name"] in table for r in short_report["formulations"])
    assert all(f"| {s['name']} | exact |" in table for s in short_report["state_sets"]["sets"])


@pytest.mark.parametrize(
    "argv, fragment",
    [
        (["--horizon", "0"], "--horizon"),
        (["--torque-limit", "-1"], "torque-limit"),
        (["--torque-limit", "nan"], "torque-limit"),
        (["--sweep", "25,abc"], "--sweep"),
        (["--scenario", "no-such-scenario"], "no-such-scenario"),
    ],
)
def test_bad_input_exits_2_with_one_line(argv, fragment, capsys, tmp_path):
    with pytest.raises(SystemExit) as e:
        code = bench.main([*argv, "--out", str(tmp_path / "b")])
        raise SystemExit(code)
    assert e.value.code == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and fragment in err, err
    assert not (tmp_path / "b").exists()


def test_installed_peers_agree_with_the_reference():
    # Peers are optional ([bench] extra); each present one must solve the same
    # QP. Tolerances: cvxpy + Clarabel at its defaults 1e-4 N*m (measured
    # 4e-6), do-mpc's IPOPT at tol 1e-10: 1e-5 N*m (measured 1e-7).
    design = dataclasses.replace(design_for(Scenario()), torque_limit=3.0)
    peers, skipped = make_peers(design=design, horizon=60)
    if not peers:
        pytest.skip("no peer installed: " + "; ".join(f"{n}: {r}" for n, r in skipped))
    reference = ReferenceMpcProblem(design=design, horizon=60)
    tolerance = {"cvxpy + Clarabel": 1e-4, "do-mpc (IPOPT)": 1e-5}
    states = [np.array(Scenario().x0), np.array([0.005, -0.02, -0.01, 0.05])]
    for peer in peers:
        for x in states:
            u_ref = reference.solve(x)[0]
            assert abs(peer.solve(x) - u_ref) <= tolerance[peer.name], peer.name
