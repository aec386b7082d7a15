"""The trajectory-optimisation oracle (acrobot_drake/nmpc/oracle.py): its integrator's derivatives,
a verdict where a controller is known to succeed (checked against an independent RK4), a verdict
where a conservation argument proves no input can succeed, its input checks, and its file/bisection
plumbing (with a stub solver, so those tests solve nothing)."""

import math

import numpy as np
import pytest

from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.nmpc.oracle import (
    COLUMNS,
    Oracle,
    OracleConfig,
    OracleResult,
    _Writer,
    check_limit,
    check_state,
    main,
    oracle_columns,
    read_rows,
    rk4_map,
    run_grid,
    run_rays,
)
from acrobot_drake.sweep.figures import oracle_grid, oracle_ray_radii
from acrobot_drake.sweep.spec import GridSlice, RaySet, SweepSpec


@pytest.fixture(scope="module")
def model():
    return AcrobotModel.from_plant()


@pytest.fixture(scope="module")
def oracle(model):
    return Oracle(model=model)


def test_rk4_map_values_and_derivatives(model):
    rng = np.random.default_rng(1)
    x = rng.normal(size=(5, 4)) * [0.5, 2.0, 0.5, 2.0]
    u = rng.uniform(-3, 3, size=5)
    h, sub = 0.12, 3
    y, Gx, Gu, Gh = rk4_map(model, x, u, h, sub)
    # The values are `sub` of the model's own RK4 steps (same arithmetic: to rounding).
    ref = x.copy()
    for _ in range(sub):
        ref = model.rk4_step(ref, u, h / sub)
    np.testing.assert_allclose(y, ref, rtol=0, atol=1e-13)
    # Central differences, step 1e-6: truncation ~1e-12 * third derivative, rounding ~1e-10;
    # 1e-7 relative to the largest entry is far above both and far below any formula error.
    e = 1e-6

    def phi(xx, uu, hh):
        return rk4_map(model, xx, uu, hh, sub, derivatives=False)[0]

    fd_h = (phi(x, u, h + e) - phi(x, u, h - e)) / (2 * e)
    np.testing.assert_allclose(Gh, fd_h, atol=1e-7 * np.abs(fd_h).max())
    fd_u = (phi(x, u + e, h) - phi(x, u - e, h)) / (2 * e)
    np.testing.assert_allclose(Gu, fd_u, atol=1e-7 * np.abs(fd_u).max())
    for j in range(4):
        dx = np.zeros(4)
        dx[j] = e
        fd = (phi(x + dx, u, h) - phi(x - dx, u, h)) / (2 * e)
        np.testing.assert_allclose(Gx[:, :, j], fd, atol=1e-7 * np.abs(fd).max())


def _rk4_fine(model, x, u, h, steps):
    """An RK4 written here (not the module's), with `steps` steps of h / steps, u held."""
    s = h / steps
    for _ in range(steps):
        k1 = model.f(x, u)
        k2 = model.f(x + 0.5 * s * k1, u)
        k3 = model.f(x + 0.5 * s * k2, u)
        k4 = model.f(x + s * k3, u)
        x = x + s / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_reaches_upright_from_a_state_clipped_lqr_balances(model, oracle):
    x0 = np.array([0.01, 0.0, 0.0, 0.0])
    limit = 3.0
    # Premise: clipped LQR (the scenario's gain, 10 ms ZOH) balances from x0 on the model.
    x = x0.copy()
    for _ in range(500):
        u = float(np.clip(-oracle.K @ x, -limit, limit))
        x = _rk4_fine(model, x, u, oracle.dt, 5)
    assert np.linalg.norm(x) < 1e-3
    res = oracle.solve(x0, limit)
    assert res.reached, res.status
    cfg = oracle.config
    assert cfg.t_min <= res.final_time <= cfg.t_max
    np.testing.assert_array_equal(res.X[0], x0)
    # x_N = 0 is a bound constraint: SNOPT keeps bounds exactly (to its feasibility tolerance 1e-9).
    assert np.linalg.norm(res.X[-1]) <= 1e-8
    assert np.max(np.abs(res.U)) <= limit * (1 + 1e-12)
    assert np.max(np.abs(res.X[:, [0, 2]])) <= cfg.lost_angle + 1e-9
    # The dynamics: each interval integrated from its node by the RK4 above with 200 steps (error
    # ~1e-12) lands on the next node within 1e-4 (the oracle's defect_tol; its 8-substep RK4 at
    # h = T / 40 <= 0.15 s is ~1e-6 off on the trajectories here).
    h = res.final_time / cfg.intervals
    defects = [
        np.linalg.norm(_rk4_fine(model, res.X[k], res.U[k], h, 200) - res.X[k + 1]) for k in range(cfg.intervals)
    ]
    assert max(defects) <= 1e-4
    assert res.max_defect <= 1e-4
    assert abs(max(defects) - res.max_defect) <= 1e-7  # DOP853 and this RK4 agree on the defect
    row = res.row()
    assert row["verdict"] == "reached" and row["final_time_s"] == res.final_time


def test_momentum_argument_premise(model):
    """The shoulder is unactuated and M does not depend on q1, so p1 = M11 q1dot + M12 q2dot (the
    momentum conjugate to q1, the angular momentum about the pivot) obeys dp1/dt = dL/dq1 =
    g1 sin q1 + g2 sin(q1 + q2) - b1 q1dot, whatever the elbow torque u."""
    a, d, e, bb, g1, g2 = model._constants()
    assert model.b1 == 0.0 and model.act1 == 0.0
    rng = np.random.default_rng(2)
    for _ in range(20):
        x = rng.normal(size=4) * [1.0, 3.0, 1.0, 3.0]
        u = rng.uniform(-10, 10)
        q1, v1, q2, v2 = x
        xdot = model.f(x, u)
        a1, a2 = xdot[1], xdot[3]
        # d/dt (M11 v1 + M12 v2), dM11/dq2 = -2 bb sin q2, dM12/dq2 = -bb sin q2.
        dp1 = (a + 2 * bb * np.cos(q2)) * a1 + (d + bb * np.cos(q2)) * a2 - bb * np.sin(q2) * v2 * (2 * v1 + v2)
        # Rounding of O(100) terms: 1e-9 relative.
        assert dp1 == pytest.approx(g1 * np.sin(q1) + g2 * np.sin(q1 + q2), abs=1e-9 * (1 + abs(g1) * 100))


def test_no_solution_where_momentum_forbids_it(model):
    """|dp1/dt| <= g1 + g2, so reaching p1 = 0 by t_max needs |p1(0)| <= (g1 + g2) t_max for any
    input, with or without the angle bound (kept here: unbounded, the solver's iterates blow up and
    it takes minutes to give up). With t_max = 2 s, from q1dot = 15 rad/s at q = 0 it is ~1.3x that."""
    config = OracleConfig(t_max=2.0, attempts=2, major_iterations=100, time_limit=10.0)
    oracle = Oracle(config, model=model)
    a, d, e, bb, g1, g2 = model._constants()
    x0 = np.array([0.0, 15.0, 0.0, 0.0])
    p1 = (a + 2 * bb) * x0[1]
    assert abs(p1) > 1.2 * (g1 + g2) * config.t_max
    res = oracle.solve(x0, 3.0)
    assert not res.reached
    assert res.verdict == "not found (local)" and math.isnan(res.final_time)


@pytest.mark.parametrize(
    "x0, message",
    [([0.1, 0, 0], "4 numbers"), ([np.nan, 0, 0, 0], "finite"), (["a", 0, 0, 0], "4 numbers"), (None, "4 numbers")],
)
def test_bad_states_rejected(x0, message):
    with pytest.raises(ValueError, match=message):
        check_state(x0)


@pytest.mark.parametrize("limit", [-3.0, 0.0, math.nan, math.inf, True, "3"])
def test_bad_limits_rejected(limit):
    with pytest.raises(ValueError, match="torque_limit"):
        check_limit(limit)


@pytest.mark.parametrize(
    "field, value",
    [("t_max", 0.1), ("intervals", 0), ("lost_angle", -1.0), ("objective", "fast"), ("defect_tol", math.nan)],
)
def test_bad_configs_rejected(field, value):
    with pytest.raises(ValueError, match=field.split("_")[0]):
        OracleConfig(**{field: value}).check()


def test_solve_rejects_bad_inputs_before_solving(oracle):
    with pytest.raises(ValueError, match="finite"):
        oracle.solve([0.0, math.nan, 0.0, 0.0], 3.0)
    with pytest.raises(ValueError, match="torque_limit"):
        oracle.solve([0.01, 0.0, 0.0, 0.0], -1.0)
    with pytest.raises(ValueError, match="warm"):
        oracle.solve([0.01, 0.0, 0.0, 0.0], 3.0, warm=(np.zeros((3, 4)), np.zeros(2), 1.0))


def test_command_rejects_bad_options(capsys):
    assert main(["--x0", "nan", "0", "0", "0"]) == 2
    assert "finite" in capsys.readouterr().err
    assert main(["--x0", "0", "0", "0", "0", "--torque-limits", "-3"]) == 2
    assert "torque_limit" in capsys.readouterr().err
    assert main(["--rays", "acrobot_drake/sweep/examples/rays-oracle.yaml"]) == 2
    assert "--out" in capsys.readouterr().err
    assert main(["--grid", "no-such-spec.yaml", "--out", "x.csv"]) == 2
    assert "no-such-spec.yaml" in capsys.readouterr().err


class _StubOracle:
    """solve() says reached iff |x0| < threshold; counts its calls (no NLP)."""

    def __init__(self, threshold):
        self.threshold, self.calls, self.config = threshold, 0, OracleConfig()

    def solve(self, x0, torque_limit, *, warm=None):
        self.calls += 1
        x0 = np.asarray(x0, dtype=float)
        ok = bool(np.linalg.norm(x0) < self.threshold)
        N = self.config.intervals
        return OracleResult(
            x0=x0,
            torque_limit=float(torque_limit),
            reached=ok,
            final_time=2.0 if ok else math.nan,
            cost=1.0 if ok else math.nan,
            X=np.zeros((N + 1, 4)),
            U=np.zeros(N),
            solve_wall_s=0.0,
            solve_cpu_s=0.0,
            status="info 1: optimal" if ok else "info 13: nonlinear infeasibilities minimized",
            attempts=1,
            guess="stub",
            max_defect=0.0,
            max_abs_u=0.0,
            max_abs_q=0.0,
            terminal_norm=0.0,
            T=2.0,
        )


def test_bisection_file_and_resume(tmp_path):
    spec = SweepSpec(grids=[], rays=[RaySet(fan_num=4, max_radius=0.8, bisection_steps=7)])
    path = tmp_path / "rays.csv"
    stub = _StubOracle(0.3)
    writer = _Writer(path, resume=False)
    summary = run_rays(stub, spec, [3.0, 5.0], writer)
    writer.close()
    assert stub.calls == 4 * 2 * 7
    for s in summary:  # the bracket holds the threshold and has the bisection's width
        assert s["radius"] < 0.3 <= s["upper"]
        assert s["upper"] - s["radius"] == pytest.approx(0.8 / 2**7)
    rows = read_rows(path)
    assert len(rows) == 56 and list(rows[0]) == list(COLUMNS)
    assert all(isinstance(r["reached"], bool) and isinstance(r["step"], int) for r in rows)
    # The figures' reading of the file gives the bisection's radii, per direction.
    radii = oracle_ray_radii(oracle_columns(path), spec.rays[0].unit_directions(), 5.0)
    np.testing.assert_array_equal(radii, [s["radius"] for s in summary if s["torque_limit"] == 5.0])
    # Resume: nothing is solved again and the brackets are the same.
    stub2 = _StubOracle(0.3)
    writer = _Writer(path, resume=True)
    again = run_rays(stub2, spec, [3.0, 5.0], writer)
    writer.close()
    assert stub2.calls == 0 and again == summary
    assert len(read_rows(path)) == 56


def test_grid_file_matches_cells(tmp_path):
    grid = GridSlice(num=[5, 3])  # the default slice's span and shear, coarser
    spec = SweepSpec(grids=[grid])
    path = tmp_path / "grid.csv"
    stub = _StubOracle(0.15)
    writer = _Writer(path, resume=False)
    run_grid(stub, spec, [3.0], writer)
    writer.close()
    assert stub.calls == 15
    codes = oracle_grid(oracle_columns(path), grid, 3.0)
    va, vb = grid.values()
    expected = [[int(np.linalg.norm(grid.point(x, y)) < 0.15) for y in vb] for x in va]
    np.testing.assert_array_equal(codes, expected)
    assert 0 < codes.sum() < codes.size  # both verdicts occur, so the match is not vacuous
    assert oracle_grid(oracle_columns(path), grid, 5.0) is None  # no rows at that limit
