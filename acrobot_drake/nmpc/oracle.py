"""The oracle: does *any* input |u| <= limit bring the acrobot from x0 to upright?

"The best any controller can do", as a trajectory optimisation per initial state:

    find       T in [t_min, t_max] s, inputs u_0..u_{N-1} (each held over an interval h = T / N),
               states x_0..x_N (rad, rad/s, public order)
    minimise   (h / dt) * sum_k (x_k^T Q x_k + R u_k^2)          (the project's cost, as a Riemann sum)
    subject to x_0 = x0,  x_N = 0 (upright at rest; or |x_N| <= terminal_radius),
               x_{k+1} = Phi(x_k, u_k, h)    (``substeps`` classical RK4 steps of the URDF model, u held),
               |u_k| <= torque_limit,
               |q1_k|, |q2_k| <= lost_angle at every node (default 1 rad, the sweep's "lost" rule).

**Why multiple shooting on the analytic model, not Drake's DirectCollocation.** The dynamics are
:class:`acrobot_drake.nmpc.model.AcrobotModel` (read from the URDF plant; tests prove f and its
Jacobians equal to the MultibodyPlant's), so no third model is written. DirectCollocation needs a
Drake System with AutoDiff: inside DirectCollocation a prototype measured the MultibodyPlant's
AutoDiff ~11x slower than Drake's analytic AcrobotPlant (which is not the URDF's model), and
wrapping the numpy model as an AutoDiff System would be slower still. Here one Drake constraint
holds all N defects, evaluated batched over the intervals with exact Jacobians (the model's RK4
Jacobians, and d/dh of the RK4 map derived below), its sparsity declared to SNOPT. Inputs held
over each interval (zero-order hold) are what a sampled controller applies, so a solution is an
input signal a digital controller could play; the defect of each interval is checked afterwards
against an independent integrator (scipy's DOP853 at rtol 1e-10).

**Feasibility, not optimality, is the verdict.** x_N = 0 is an equilibrium (u = 0 holds it), so
"reach upright within t_max, then hold" is exactly the terminal constraint. A state is
``reached`` when some attempt returns a point whose validated defects are <= ``defect_tol``, whose
|u| <= limit, |q| <= lost_angle at the nodes and |x_N| <= terminal_radius (+1e-6), whatever SNOPT's
optimality status (its cost only regularises). ``not found`` means every attempt (guesses: a
warm start if given, a clipped-LQR rollout, straight lines to upright at two durations, seeded
random perturbations) failed: a **local** solver's verdict, not a proof of infeasibility.

**The angle bound is on by default** (lost_angle = 1 rad, as the sweep's default spec): the sweep
counts a run lost once |q1| or |q2| passes it, so the oracle answers "the best any controller can
do *under the sweep's rule*", and its radii compare with the sweep's. ``lost_angle = inf`` asks the
other question (any trajectory, swing-ups through large angles included).

Command: ``python -m acrobot_drake.nmpc.oracle --help`` (points, rays, grid cells; CSV/Parquet).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
import math
import sys
import time
from pathlib import Path

import numpy as np

from acrobot_drake.nmpc.model import AcrobotModel

#: SNOPT's exit codes Drake reports in ``get_solver_details().info`` (SNOPT 7 manual, the ones met here).
SNOPT_INFO = {
    1: "optimal",
    2: "feasible, objective unbounded",
    3: "requested accuracy not achieved",
    11: "infeasible linear constraints",
    13: "nonlinear infeasibilities minimized",
    14: "linear infeasibilities minimized",
    31: "iteration limit",
    32: "major iteration limit",
    34: "time limit",
    41: "numerical difficulties",
    42: "singular basis",
    43: "cannot satisfy general constraints",
}


@dataclasses.dataclass(frozen=True)
class OracleConfig:
    """The oracle's problem and solver settings (SI units).

    Attributes:
        intervals: N, zero-order-hold input intervals; h = T / N.
        substeps: RK4 steps per interval (so the RK4 step is T / (N substeps) <= 0.019 s at the
            defaults, T <= 6 s).
        t_min, t_max: the final time's range, s.
        lost_angle: |q1|, |q2| bound at the nodes, rad (inf: none).
        terminal_radius: 0 for x_N = 0 exactly, else |x_N| <= terminal_radius (Euclidean norm of
            the mixed rad, rad/s vector).
        objective: "cost" ((h/dt) sum x^T Q x + R u^2) or "time" (minimise T).
        major_iterations: SNOPT's major iteration cap per attempt.
        time_limit: SNOPT's time cap per attempt, s.
        attempts: at most this many initial guesses per state (warm start first, if given).
        seed: seeds the random guesses (numpy default_rng).
        defect_tol: the largest accepted per-interval defect against DOP853 (mixed rad, rad/s).
    """

    intervals: int = 40
    substeps: int = 8
    t_min: float = 0.5
    t_max: float = 6.0
    lost_angle: float = 1.0
    terminal_radius: float = 0.0
    objective: str = "cost"
    major_iterations: int = 300
    time_limit: float = 30.0
    attempts: int = 4
    seed: int = 0
    defect_tol: float = 1e-4

    def check(self) -> OracleConfig:
        """Raises ValueError naming the first bad field."""
        for name in ("intervals", "substeps", "major_iterations", "attempts"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for name in ("t_min", "t_max", "time_limit", "defect_tol"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be a finite number > 0, got {v!r}")
        if not self.t_max >= self.t_min:
            raise ValueError(f"t_max ({self.t_max!r} s) must be >= t_min ({self.t_min!r} s)")
        if not (isinstance(self.lost_angle, (int, float)) and self.lost_angle > 0):
            raise ValueError(f"lost_angle must be > 0 rad (inf: none), got {self.lost_angle!r}")
        if not (isinstance(self.terminal_radius, (int, float)) and 0 <= self.terminal_radius < math.inf):
            raise ValueError(f"terminal_radius must be a finite number >= 0, got {self.terminal_radius!r}")
        if self.objective not in ("cost", "time"):
            raise ValueError(f"objective must be 'cost' or 'time', got {self.objective!r}")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise ValueError(f"seed must be an integer >= 0, got {self.seed!r}")
        return self


@dataclasses.dataclass
class OracleResult:
    """One state's verdict.

    Attributes:
        x0: (4,) the initial state. torque_limit: N*m.
        reached: a validated trajectory to upright was found.
        final_time: T of the returned trajectory, s (nan when not reached).
        cost: (h/dt) sum x^T Q x + R u^2 of it (nan when not reached).
        X: (N + 1, 4), U: (N,) the best attempt's trajectory (the reached one, else the last).
        solve_wall_s, solve_cpu_s: total over the attempts, s.
        status: SNOPT's exit of the returned attempt, "info <code>: <text>".
        attempts: attempts made. guess: the guess of the returned attempt.
        max_defect: its largest per-interval defect against DOP853. max_abs_u: N*m.
        max_abs_q: largest |q1|, |q2| over the nodes, rad. terminal_norm: |x_N|.
        T: the returned attempt's final time (also when not reached), s.
    """

    x0: np.ndarray
    torque_limit: float
    reached: bool
    final_time: float
    cost: float
    X: np.ndarray
    U: np.ndarray
    solve_wall_s: float
    solve_cpu_s: float
    status: str
    attempts: int
    guess: str
    max_defect: float
    max_abs_u: float
    max_abs_q: float
    terminal_norm: float
    T: float = math.nan

    @property
    def verdict(self) -> str:
        return "reached" if self.reached else "not found (local)"

    def row(self) -> dict:
        """The plain columns written to the output file (see :data:`COLUMNS`)."""
        return {
            **{f"x0_{n}": float(v) for n, v in zip(STATE_NAMES, self.x0, strict=True)},
            "torque_limit": float(self.torque_limit),
            "verdict": self.verdict,
            "reached": bool(self.reached),
            "final_time_s": float(self.final_time),
            "cost": float(self.cost),
            "solve_wall_s": float(self.solve_wall_s),
            "solve_cpu_s": float(self.solve_cpu_s),
            "solver_status": self.status,
            "attempts": int(self.attempts),
            "guess": self.guess,
            "max_defect": float(self.max_defect),
            "max_abs_u": float(self.max_abs_u),
            "max_abs_q": float(self.max_abs_q),
        }


STATE_NAMES = ("q1", "q1dot", "q2", "q2dot")


def rk4_map(model: AcrobotModel, x: np.ndarray, u: np.ndarray, h: float, substeps: int, *, derivatives=True):
    """Phi(x, u, h): ``substeps`` RK4 steps of length h / substeps with u held, batched, and its derivatives.

    The RK4 step of length s: k1 = f(y), k2 = f(y + s/2 k1), k3 = f(y + s/2 k2), k4 = f(y + s k3),
    y+ = y + s/6 (k1 + 2 k2 + 2 k3 + k4); d/ds by the chain rule through the stages:
    dk2/ds = J2 k1/2, dk3/ds = J3 (k2/2 + s/2 dk2/ds), dk4/ds = J4 (k3 + s dk3/ds),
    dy+/ds = (k1 + 2 k2 + 2 k3 + k4)/6 + s/6 (2 dk2/ds + 2 dk3/ds + dk4/ds), J_i = df/dy at stage i.
    The derivatives in (y, u) are the model's own (:meth:`AcrobotModel.rk4_step_and_jacobians`).

    Args:
        x: (K, 4) states. u: (K,) inputs, N*m. h: the interval, s. substeps: RK4 steps per interval.

    Returns:
        (y (K, 4), Gx (K, 4, 4) dPhi/dx, Gu (K, 4) dPhi/du, Gh (K, 4) dPhi/dh); the last three None
        without ``derivatives``.
    """
    y = np.array(x, dtype=float)
    u = np.asarray(u, dtype=float)
    s = float(h) / substeps
    if not derivatives:
        for _ in range(substeps):
            y = model.rk4_step(y, u, s)
        return y, None, None, None
    K = y.shape[0]
    Gx = np.broadcast_to(np.eye(4), (K, 4, 4)).copy()
    Gu = np.zeros((K, 4))
    Gh = np.zeros((K, 4))
    for _ in range(substeps):
        k1 = model.f(y, u)
        y2 = y + 0.5 * s * k1
        k2 = model.f(y2, u)
        y3 = y + 0.5 * s * k2
        k3 = model.f(y3, u)
        y4 = y + s * k3
        _, J = model.f_and_jacobians(np.stack([y2, y3, y4]), u)
        Jx2, Jx3, Jx4 = J[0, ..., :4], J[1, ..., :4], J[2, ..., :4]
        k4 = model.f(y4, u)
        dk2 = np.einsum("kij,kj->ki", Jx2, 0.5 * k1)
        dk3 = np.einsum("kij,kj->ki", Jx3, 0.5 * k2 + 0.5 * s * dk2)
        dk4 = np.einsum("kij,kj->ki", Jx4, k3 + s * dk3)
        dyds = (k1 + 2.0 * (k2 + k3) + k4) / 6.0 + (s / 6.0) * (2.0 * (dk2 + dk3) + dk4)
        y_next, G = model.rk4_step_and_jacobians(y, u, s)
        A, b = G[..., :4], G[..., 4]
        Gx = A @ Gx
        Gu = np.einsum("kij,kj->ki", A, Gu) + b
        Gh = np.einsum("kij,kj->ki", A, Gh) + dyds / substeps
        y = y_next
    return y, Gx, Gu, Gh


class _Defects:
    """z = [X ((N+1)*4), U (N), T] -> (N*4,) defects Phi(x_k, u_k, T/N) - x_{k+1}, doubles or AutoDiffXd."""

    def __init__(self, model: AcrobotModel, N: int, substeps: int):
        self.model, self.N, self.substeps = model, N, substeps

    def pattern(self) -> list[tuple[int, int]]:
        """The Jacobian's nonzeros (row, column in z)."""
        N, pairs = self.N, []
        for k in range(N):
            for i in range(4):
                row = 4 * k + i
                pairs += [(row, 4 * k + j) for j in range(4)]
                pairs += [(row, 4 * (k + 1) + i), (row, 4 * (N + 1) + k), (row, 5 * N + 4)]
        return pairs

    def __call__(self, z):
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        N = self.N
        autodiff = z.dtype == object
        v = ExtractValue(z)[:, 0] if autodiff else np.asarray(z, dtype=float)
        X = v[: 4 * (N + 1)].reshape(N + 1, 4)
        U = v[4 * (N + 1) : 4 * (N + 1) + N]
        T = v[-1]
        y, Gx, Gu, Gh = rk4_map(self.model, X[:-1], U, T / N, self.substeps, derivatives=autodiff)
        defects = (y - X[1:]).ravel()
        if not autodiff:
            return defects
        gz = ExtractGradient(z)  # (len z, n derivatives): the identity when SNOPT calls
        nd = gz.shape[1]
        gX = gz[: 4 * (N + 1)].reshape(N + 1, 4, nd)
        gU = gz[4 * (N + 1) : 4 * (N + 1) + N]
        gT = gz[-1]
        grad = np.einsum("kij,kjd->kid", Gx, gX[:-1]) + Gu[:, :, None] * gU[:, None, :]
        grad += (Gh / N)[:, :, None] * gT[None, None, :] - gX[1:]
        return InitializeAutoDiff(defects, grad.reshape(4 * N, nd))[:, 0]


class _Cost:
    """z -> (T / (N dt)) sum_k (x_k^T Q x_k + R u_k^2), or T."""

    def __init__(self, N: int, Q: np.ndarray, R: float, dt: float, objective: str):
        self.N, self.Q, self.R, self.dt, self.objective = N, Q, R, dt, objective

    def __call__(self, z):
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        N = self.N
        autodiff = z.dtype == object
        v = ExtractValue(z)[:, 0] if autodiff else np.asarray(z, dtype=float)
        g = np.zeros(v.size)
        if self.objective == "time":
            c = v[-1]
            g[-1] = 1.0
        else:
            X = v[: 4 * N].reshape(N, 4)  # x_0 .. x_{N-1}
            U = v[4 * (N + 1) : 4 * (N + 1) + N]
            w = v[-1] / (N * self.dt)
            stage = float(np.einsum("ki,ij,kj->", X, self.Q, X) + self.R * U @ U)
            c = w * stage
            g[: 4 * N] = (2.0 * w * X @ self.Q).ravel()
            g[4 * (N + 1) : 4 * (N + 1) + N] = 2.0 * w * self.R * U
            g[-1] = stage / (N * self.dt)
        if not autodiff:
            return c
        return InitializeAutoDiff(np.array([c]), (g @ ExtractGradient(z))[None, :])[0, 0]


def check_state(x0, what: str = "x0") -> np.ndarray:
    """(4,) finite floats, else ValueError naming ``what``."""
    try:
        x = np.asarray(x0, dtype=float)
    except (TypeError, ValueError):
        raise ValueError(f"{what} must be 4 numbers [q1, q1dot, q2, q2dot], got {x0!r}") from None
    if x.shape != (4,):
        raise ValueError(f"{what} must be 4 numbers [q1, q1dot, q2, q2dot], got shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ValueError(f"{what} must be finite, got {x.tolist()!r}")
    return x


def check_limit(torque_limit) -> float:
    """A torque limit > 0 (N*m, finite), else ValueError."""
    if isinstance(torque_limit, bool) or not isinstance(torque_limit, (int, float, np.floating)):
        raise ValueError(f"torque_limit must be a number (N*m), got {torque_limit!r}")
    if not (math.isfinite(torque_limit) and torque_limit > 0):
        raise ValueError(f"torque_limit must be finite and > 0 N*m, got {torque_limit!r}")
    return float(torque_limit)


class Oracle:
    """The oracle's NLP, built once (a Drake MathematicalProgram), solved per (x0, limit) by SNOPT.

    Use::

        oracle = Oracle()                                  # URDF model, the torque-limited scenario's Q, R, dt
        result = oracle.solve([0.02, 0, 0, 0], 3.0)
        result.reached, result.final_time, result.U

    An instance holds constants and the program whose bounds every solve overwrites (x0, limit):
    nothing carries from one solve to the next except through the ``warm`` argument.
    """

    def __init__(self, config: OracleConfig | None = None, *, model: AcrobotModel | None = None, scenario=None):
        """
        Args:
            config: the problem and solver settings (default :class:`OracleConfig`).
            model: the analytic model (default: from the URDF plant).
            scenario: supplies Q, R, dt and the clipped-LQR gain of the guesses (default: the
                shipped ``torque-limited`` scenario; its own limit is replaced per solve).
        """
        from pydrake.solvers import MathematicalProgram, SnoptSolver, SolverOptions

        from acrobot_drake.design import design_for
        from acrobot_drake.scenario import load_scenario, validate

        self.config = (config or OracleConfig()).check()
        self.model = model or AcrobotModel.from_plant()
        scenario = validate(scenario or load_scenario("torque-limited"))
        design = design_for(scenario)
        self.Q, self.R, self.dt = np.asarray(design.Q), float(design.R[0, 0]), float(scenario.dt)
        self.K = np.asarray(design.K[0], dtype=float)
        cfg, N = self.config, self.config.intervals
        prog = MathematicalProgram()
        self.X = prog.NewContinuousVariables(N + 1, 4, "x")
        self.U = prog.NewContinuousVariables(N, "u")
        self.T = prog.NewContinuousVariables(1, "T")[0]
        self.z = np.concatenate([self.X.ravel(), self.U, [self.T]])
        self.initial = prog.AddBoundingBoxConstraint(np.zeros(4), np.zeros(4), self.X[0])
        if cfg.terminal_radius == 0.0:
            prog.AddBoundingBoxConstraint(np.zeros(4), np.zeros(4), self.X[N])
        else:
            prog.AddConstraint(
                lambda x: np.array([x @ x]), np.array([0.0]), np.array([cfg.terminal_radius**2]), self.X[N]
            )
        self.input_bounds = prog.AddBoundingBoxConstraint(-1.0, 1.0, self.U)
        if math.isfinite(cfg.lost_angle):
            angles = np.concatenate([self.X[1:N, 0], self.X[1:N, 2]])
            prog.AddBoundingBoxConstraint(-cfg.lost_angle, cfg.lost_angle, angles)
        prog.AddBoundingBoxConstraint(cfg.t_min, cfg.t_max, self.T)
        self.defects = _Defects(self.model, N, cfg.substeps)
        binding = prog.AddConstraint(self.defects, np.zeros(4 * N), np.zeros(4 * N), self.z, "rk4 defects")
        binding.evaluator().SetGradientSparsityPattern(self.defects.pattern())
        prog.AddCost(_Cost(N, self.Q, self.R, self.dt, cfg.objective), self.z, "cost")
        self.prog = prog
        self.solver = SnoptSolver()
        if not self.solver.available() or not self.solver.enabled():
            raise RuntimeError("the oracle needs SNOPT, which this pydrake does not provide")
        sid = self.solver.solver_id()
        self.options = SolverOptions()
        self.options.SetOption(sid, "Major iterations limit", cfg.major_iterations)
        self.options.SetOption(sid, "Iterations limit", 200 * cfg.major_iterations)
        self.options.SetOption(sid, "Time limit", float(cfg.time_limit))
        self.options.SetOption(sid, "Major feasibility tolerance", 1e-9)
        self.options.SetOption(sid, "Major optimality tolerance", 1e-4)

    # --- guesses -----------------------------------------------------------------------------
    def _rollout_guess(self, x0: np.ndarray, limit: float, T: float):
        """Clipped LQR (the scenario's K, at dt) on the model for T s; nodes every T / N, inputs averaged."""
        N, dt = self.config.intervals, self.dt
        steps = max(N, int(round(T / dt)))
        x = np.array(x0, dtype=float)
        xs, us = [x.copy()], []
        for _ in range(steps):
            u = float(np.clip(-self.K @ x, -limit, limit))
            x = self.model.rk4_step(self.model.rk4_step(x, u, 0.5 * T / steps), u, 0.5 * T / steps)
            if not np.all(np.isfinite(x)):
                x = xs[-1].copy()
            xs.append(x.copy())
            us.append(u)
        xs, us = np.asarray(xs), np.asarray(us)
        idx = np.round(np.linspace(0, steps, N + 1)).astype(int)
        X = xs[idx]
        U = np.array([us[idx[k] : max(idx[k + 1], idx[k] + 1)].mean() for k in range(N)])
        return X, U, T

    def _line_guess(self, x0: np.ndarray, T: float, rng=None, limit: float = 0.0):
        N = self.config.intervals
        s = np.linspace(0.0, 1.0, N + 1)[:, None]
        X = (1.0 - s) * x0[None, :]
        U = np.zeros(N)
        if rng is not None:
            X = X + rng.normal(0.0, 0.05, size=X.shape) * np.sin(np.pi * s)
            U = rng.uniform(-limit, limit, size=N)
        return X, U, T

    def guesses(self, x0: np.ndarray, limit: float, warm=None):
        """Yields (name, X, U, T): the warm start, clipped LQR, lines to upright, seeded random ones."""
        cfg = self.config
        mid = float(np.clip(2.5, cfg.t_min, cfg.t_max))
        long = float(np.clip(5.0, cfg.t_min, cfg.t_max))
        if warm is not None:
            yield ("warm", *warm)
        yield ("clipped-lqr", *self._rollout_guess(x0, limit, mid))
        yield ("line", *self._line_guess(x0, mid))
        yield ("line-long", *self._line_guess(x0, long))
        rng = np.random.default_rng([cfg.seed, *np.round(np.abs(x0) * 1e6).astype(np.int64).tolist()])
        while True:
            T = float(rng.uniform(max(cfg.t_min, 1.0), cfg.t_max))
            yield ("random", *self._line_guess(x0, T, rng, limit))

    # --- solving -----------------------------------------------------------------------------
    def validate(self, X: np.ndarray, U: np.ndarray, T: float) -> float:
        """Largest per-interval defect |x(t_{k+1}) - x_{k+1}| with x(t) integrated by DOP853
        (rtol 1e-10, atol 1e-12) from x_k under u_k over T / N: independent of the NLP's RK4."""
        from scipy.integrate import solve_ivp

        N = self.config.intervals
        h = T / N
        worst = 0.0
        for k in range(N):
            sol = solve_ivp(
                lambda t, x, u=U[k]: self.model.f(x, u), (0.0, h), X[k], method="DOP853", rtol=1e-10, atol=1e-12
            )
            worst = max(worst, float(np.linalg.norm(sol.y[:, -1] - X[k + 1])))
        return worst

    def _accept(self, X, U, T, limit) -> tuple[bool, float, float, float, float]:
        cfg = self.config
        finite = bool(np.all(np.isfinite(X)) and np.all(np.isfinite(U)) and np.isfinite(T))
        max_u = float(np.max(np.abs(U))) if finite else math.inf
        max_q = float(np.max(np.abs(X[:, [0, 2]]))) if finite else math.inf
        terminal = float(np.linalg.norm(X[-1])) if finite else math.inf
        if not finite:
            return False, math.inf, max_u, max_q, terminal
        ok = max_u <= limit * (1 + 1e-9) and terminal <= cfg.terminal_radius + 1e-6
        ok = ok and max_q <= cfg.lost_angle + 1e-6 and cfg.t_min - 1e-9 <= T <= cfg.t_max + 1e-9
        if not ok:
            return False, math.nan, max_u, max_q, terminal
        defect = self.validate(X, U, T)
        return defect <= cfg.defect_tol, defect, max_u, max_q, terminal

    def solve(self, x0, torque_limit, *, warm=None) -> OracleResult:
        """The verdict for x0 (4,) under |u| <= torque_limit (N*m, finite > 0).

        Args:
            warm: optional (X (N+1, 4), U (N,), T) tried first (e.g. the neighbouring state's solution).

        Raises:
            ValueError: x0 not 4 finite numbers, a limit not finite and > 0, a warm start of the wrong shape.
        """
        x0 = check_state(x0)
        limit = check_limit(torque_limit)
        cfg, N = self.config, self.config.intervals
        if warm is not None:
            Xw, Uw, Tw = warm
            Xw, Uw = np.asarray(Xw, dtype=float), np.asarray(Uw, dtype=float)
            if Xw.shape != (N + 1, 4) or Uw.shape != (N,) or not np.isfinite(Tw):
                raise ValueError(f"warm must be (X ({N + 1}, 4), U ({N},), T), got shapes {Xw.shape}, {Uw.shape}")
            warm = (Xw, np.clip(Uw, -limit, limit), float(np.clip(Tw, cfg.t_min, cfg.t_max)))
        self.initial.evaluator().set_bounds(x0, x0)
        self.input_bounds.evaluator().set_bounds(np.full(N, -limit), np.full(N, limit))
        wall0, cpu0 = time.perf_counter(), time.process_time()
        best = None
        attempts = 0
        for name, Xg, Ug, Tg in self.guesses(x0, limit, warm):
            if attempts >= cfg.attempts:
                break
            attempts += 1
            Xg = np.array(Xg, dtype=float)
            Xg[0] = x0
            initial = np.concatenate([Xg.ravel(), np.clip(Ug, -limit, limit), [Tg]])
            result = self.solver.Solve(self.prog, initial, self.options)
            info = int(result.get_solver_details().info)
            z = result.GetSolution(self.z)
            X = z[: 4 * (N + 1)].reshape(N + 1, 4)
            U = z[4 * (N + 1) : 4 * (N + 1) + N]
            T = float(z[-1])
            ok, defect, max_u, max_q, terminal = self._accept(X, U, T, limit)
            status = f"info {info}: {SNOPT_INFO.get(info, 'see the SNOPT manual')}"
            best = (ok, X, U, T, status, name, defect, max_u, max_q, terminal)
            if ok:
                break
        ok, X, U, T, status, name, defect, max_u, max_q, terminal = best
        cost = math.nan
        if ok:
            cost = float((T / (N * self.dt)) * (np.einsum("ki,ij,kj->", X[:-1], self.Q, X[:-1]) + self.R * U @ U))
        return OracleResult(
            x0=x0,
            torque_limit=limit,
            reached=ok,
            final_time=T if ok else math.nan,
            cost=cost,
            X=X,
            U=U,
            solve_wall_s=time.perf_counter() - wall0,
            solve_cpu_s=time.process_time() - cpu0,
            status=status,
            attempts=attempts,
            guess=name,
            max_defect=defect,
            max_abs_u=max_u,
            max_abs_q=max_q,
            terminal_norm=terminal,
            T=T,
        )


# --- rays, grid cells, the output file ------------------------------------------------------------

#: The output file's columns, in order, and what each holds.
COLUMNS: dict[str, str] = {
    "section": "ray (a bisection step on a ray), grid (a slice cell) or point (--x0)",
    "group": "index of the spec's ray set or grid (0 for point)",
    "i": "ray index in its set (the sweep's order) or the grid's first-axis index",
    "j": "-1 for rays, the grid's second-axis index",
    "step": "bisection step on the ray (0 first), 0 otherwise",
    "torque_limit": "N*m",
    "radius": "|x0| on a ray (mixed rad, rad/s), nan otherwise",
    **{f"dir_{n}": "the ray's unit direction, nan otherwise" for n in STATE_NAMES},
    **{f"x0_{n}": "initial state, rad or rad/s" for n in STATE_NAMES},
    "verdict": "reached, or not found (local): no attempt converged to a validated trajectory",
    "reached": "true when reached",
    "final_time_s": "T of the trajectory found, s (nan when not reached)",
    "cost": "(h/dt) sum x^T Q x + R u^2 of it (nan when not reached)",
    "solve_wall_s": "wall time of all attempts, s (not reproducible)",
    "solve_cpu_s": "CPU time (process_time) of all attempts, s (not reproducible)",
    "solver_status": "SNOPT's exit of the returned attempt",
    "attempts": "initial guesses tried",
    "guess": "the guess of the returned attempt",
    "max_defect": "largest per-interval defect against DOP853 (nan: rejected before the check)",
    "max_abs_u": "N*m",
    "max_abs_q": "largest |q1|, |q2| over the nodes, rad",
    "lost_angle": "the angle bound used, rad (inf: none)",
    "t_max": "the final-time cap, s",
}


def _key(row: dict) -> tuple:
    return (row["section"], int(row["group"]), int(row["i"]), int(row["j"]), float(row["torque_limit"]))


def read_rows(path: str | Path) -> list[dict]:
    """The rows of an oracle CSV file, typed (numbers as float/int, reached as bool)."""
    rows = []
    with open(path, newline="") as f:
        for raw in csv.DictReader(f):
            row = {}
            for name, value in raw.items():
                if name in ("section", "verdict", "solver_status", "guess"):
                    row[name] = value
                elif name == "reached":
                    row[name] = value == "True"
                elif name in ("group", "i", "j", "step", "attempts"):
                    row[name] = int(value)
                else:
                    row[name] = float(value)
            rows.append(row)
    return rows


def oracle_columns(path: str | Path) -> dict[str, np.ndarray]:
    """An oracle CSV file as numpy columns (for figures)."""
    rows = read_rows(path)
    return {name: np.array([r[name] for r in rows]) for name in COLUMNS} if rows else {}


class _Writer:
    """Appends rows to a CSV file, one flush per row (so an interrupted run keeps its rows)."""

    def __init__(self, path: Path, resume: bool):
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        exists = resume and self.path.is_file() and self.path.stat().st_size > 0
        self.done = read_rows(self.path) if exists else []
        self.file = open(self.path, "a" if exists else "w", newline="")
        self.writer = csv.DictWriter(self.file, fieldnames=list(COLUMNS))
        if not exists:
            self.writer.writeheader()

    def write(self, row: dict) -> None:
        self.writer.writerow({k: row[k] for k in COLUMNS})
        self.file.flush()

    def close(self) -> None:
        self.file.close()


def _row(oracle: Oracle, res: OracleResult, **inputs) -> dict:
    row = {"section": "point", "group": 0, "i": 0, "j": -1, "step": 0, "radius": math.nan}
    row.update({f"dir_{n}": math.nan for n in STATE_NAMES})
    row.update(inputs)
    row.update(res.row())
    row["lost_angle"] = oracle.config.lost_angle
    row["t_max"] = oracle.config.t_max
    return row


def _progress(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def ray_bisection(oracle: Oracle, direction, torque_limit, *, max_radius, steps, done=(), emit=None, **inputs):
    """The sweep's bisection on one ray with the oracle's verdict: r = (lo + hi) / 2 from [0, max_radius].

    Each reached solution is the warm start of the next step (its states scaled to the new x0).
    ``done``: rows of steps already computed (resume), replayed instead of solved.

    Returns:
        (lo, hi, rows): the bracket (lo the largest reached radius, 0 if none) and the rows.
    """
    direction = np.asarray(direction, dtype=float)
    direction = direction / np.linalg.norm(direction)
    lo, hi, warm, rows = 0.0, float(max_radius), None, []
    by_step = {int(r["step"]): r for r in done}
    for step in range(int(steps)):
        radius = 0.5 * (lo + hi)
        if step in by_step:
            reached = bool(by_step[step]["reached"])
        else:
            x0 = radius * direction
            if warm is not None:
                Xw, Uw, Tw, r_w = warm
                warm_scaled = (Xw * (radius / r_w), Uw, Tw)
            res = oracle.solve(x0, torque_limit, warm=warm_scaled if warm is not None else None)
            row = _row(
                oracle,
                res,
                section="ray",
                torque_limit=float(torque_limit),
                step=step,
                radius=radius,
                **{f"dir_{n}": float(v) for n, v in zip(STATE_NAMES, direction, strict=True)},
                **inputs,
            )
            rows.append(row)
            if emit is not None:
                emit(row)
            reached = res.reached
            if reached:
                warm = (res.X, res.U, res.final_time, radius)
        if reached:
            lo = radius
        else:
            hi = radius
    return lo, hi, rows


def ray_tasks(spec, limits, steps=None, max_radius=None) -> list[dict]:
    """One task (plain data) per ray of the spec's ray sets and limit: a bisection."""
    tasks = []
    for r, rays in enumerate(spec.rays):
        dirs = rays.unit_directions()
        for limit in limits:
            for i, d in enumerate(dirs):
                tasks.append(
                    {
                        "kind": "ray",
                        "key": ("ray", r, i, -1, float(limit)),
                        "direction": [float(v) for v in d],
                        "steps": int(steps or rays.bisection_steps),
                        "max_radius": float(max_radius or rays.max_radius),
                        "label": f"ray set {r} ray {i + 1}/{len(dirs)} at {limit:g} N*m",
                    }
                )
    return tasks


def grid_tasks(spec, limits, g: int = 0) -> list[dict]:
    """One task per column of the spec's grid g and limit (its cells warm-start each other)."""
    grid = spec.grids[g]
    va, vb = grid.values()
    return [
        {
            "kind": "column",
            "key": ("grid", g, i, -1, float(limit)),
            "x0s": [grid.point(x, y) for y in vb],
            "label": f"grid {grid.label} at {limit:g} N*m: column {i + 1}/{len(va)}",
        }
        for limit in limits
        for i, x in enumerate(va)
    ]


def run_task(oracle: Oracle, task: dict, done=(), emit=None) -> list[dict]:
    """Solves one task's states (skipping those ``done`` holds); returns the new rows."""
    _, group, i, _, limit = task["key"]
    if task["kind"] == "ray":
        return ray_bisection(
            oracle,
            task["direction"],
            limit,
            max_radius=task["max_radius"],
            steps=task["steps"],
            done=done,
            emit=emit,
            group=group,
            i=i,
            j=-1,
        )[2]
    rows, warm, done_j = [], None, {int(r["j"]) for r in done}
    for j, x0 in enumerate(task["x0s"]):
        if j in done_j:
            continue
        res = oracle.solve(np.asarray(x0), limit, warm=warm)
        row = _row(oracle, res, section="grid", group=group, i=i, j=j, torque_limit=limit)
        rows.append(row)
        if emit is not None:
            emit(row)
        warm = (res.X, res.U, res.final_time) if res.reached else warm
    return rows


#: Per worker process: the oracles built so far, by config (an Oracle holds only constants and a
#: scratch program, so reusing one between tasks changes no verdict).
_ORACLES: dict = {}


def _remote_task(config: OracleConfig, task: dict, done: list[dict]) -> list[dict]:
    if config not in _ORACLES:
        _ORACLES.clear()
        _ORACLES[config] = Oracle(config)
    return run_task(_ORACLES[config], task, done)


def run_tasks(oracle: Oracle, tasks: list[dict], writer: _Writer, workers: int = 1) -> list[dict]:
    """Runs the tasks, writing every row; ``workers`` >= 2 runs them on a local Dask cluster of
    that many processes (as the sweep's engine does), else in this process. Returns every row
    of the tasks (those the file already held, then the new ones)."""
    done: dict[tuple, list[dict]] = {}
    for row in writer.done:
        if row["section"] in ("ray", "grid"):
            key = (row["section"], int(row["group"]), int(row["i"]), -1, float(row["torque_limit"]))
            done.setdefault(key, []).append(row)
    rows: list[dict] = []

    def finished(task, new, seconds):
        cpu = sum(r["solve_cpu_s"] for r in new)
        mine = done.get(task["key"], []) + new
        text = f"{len(new)} solves now, {cpu:.1f} s CPU, {seconds:.1f} s wall"
        if task["kind"] == "ray":
            ok = [r["radius"] for r in mine if r["reached"]]
            bad = [r["radius"] for r in mine if not r["reached"]]
            lo, hi = max(ok, default=0.0), min(bad, default=task["max_radius"])
            _progress(f"{task['label']}: radius in [{lo:.4g}, {hi:.4g}) ({text})")
        else:
            _progress(f"{task['label']}: {sum(r['reached'] for r in mine)} of {len(task['x0s'])} reached ({text})")
        rows.extend(mine)

    if workers <= 1:
        for task in tasks:
            wall0 = time.perf_counter()
            new = run_task(oracle, task, done.get(task["key"], ()), emit=writer.write)
            finished(task, new, time.perf_counter() - wall0)
        return rows
    from distributed import Client, LocalCluster, as_completed

    cluster = LocalCluster(
        n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None, host="127.0.0.1"
    )
    client = Client(cluster)
    try:
        wall0 = time.perf_counter()
        futures = {
            client.submit(_remote_task, oracle.config, task, done.get(task["key"], []), pure=False): task
            for task in tasks
        }
        for future in as_completed(list(futures)):
            new = future.result()
            for row in new:
                writer.write(row)
            finished(futures[future], new, time.perf_counter() - wall0)
    finally:
        client.close()
        cluster.close()
    return rows


def ray_summary(rows: list[dict]) -> list[dict]:
    """Per (ray set, ray, limit) of bisection rows: the bracket [radius, upper)."""
    out: dict[tuple, dict] = {}
    for r in rows:
        if r["section"] != "ray":
            continue
        key = (int(r["group"]), int(r["i"]), float(r["torque_limit"]))
        s = out.setdefault(key, {"group": key[0], "i": key[1], "torque_limit": key[2], "radius": 0.0, "upper": None})
        if r["reached"]:
            s["radius"] = max(s["radius"], float(r["radius"]))
        else:
            s["upper"] = float(r["radius"]) if s["upper"] is None else min(s["upper"], float(r["radius"]))
    return [out[k] for k in sorted(out)]


def run_rays(oracle: Oracle, spec, limits, writer: _Writer, steps=None, max_radius=None, workers: int = 1):
    """Every ray of the spec's ray sets at every limit; returns a summary row per ray and limit
    (``upper`` None when every step reached: the bracket's top is max_radius)."""
    return ray_summary(run_tasks(oracle, ray_tasks(spec, limits, steps, max_radius), writer, workers))


def run_grid(oracle: Oracle, spec, limits, writer: _Writer, *, g: int = 0, workers: int = 1) -> list[dict]:
    """Every cell of the spec's grid g at every limit, column by column; a reached cell's solution
    warm-starts the next cell of its column. Returns the rows."""
    return run_tasks(oracle, grid_tasks(spec, limits, g), writer, workers)


def compare_table(sweep_dir: str | Path, oracle_file: str | Path) -> str:
    """A markdown table per ray and limit: each controller's radius in a finished sweep (its
    ``runs.parquet`` and ``sweep.yaml``), the oracle's, and each controller's ratio to it.

    The radius is the lower end of each bisection bracket (the sweep's rule and the oracle's);
    rays are matched by direction, limits by value; a ray the oracle file lacks is left out.
    """
    import pyarrow.parquet as pq

    from acrobot_drake.sweep.figures import oracle_ray_radii
    from acrobot_drake.sweep.spec import load_spec
    from acrobot_drake.sweep.summary import columns, ray_radii

    sweep_dir = Path(sweep_dir)
    spec = load_spec(sweep_dir / "sweep.yaml")
    cols = columns(pq.read_table(sweep_dir / "runs.parquet"))
    oracle = oracle_columns(oracle_file)
    head = ["rays", "ray", "direction [q1, q1dot, q2, q2dot]", "limit (N·m)", *spec.controllers, "oracle"]
    head += [f"{c}/oracle" for c in spec.controllers]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r, rays in enumerate(spec.rays):
        dirs = rays.unit_directions()
        for limit in spec.torque_limits:
            mine = oracle_ray_radii(oracle, dirs, limit)
            if mine is None:
                continue
            radii = {c: ray_radii(cols, spec, r, limit, c)["radius"] for c in spec.controllers}
            for i, d in enumerate(dirs):
                if not np.isfinite(mine[i]):
                    continue
                ratios = [f"{radii[c][i] / mine[i]:.2f}" if mine[i] > 0 else "–" for c in spec.controllers]
                cells = [rays.name or f"rays{r}", str(i), "[" + ", ".join(f"{v:.3g}" for v in d) + "]", f"{limit:g}"]
                cells += [f"{radii[c][i]:.4g}" for c in spec.controllers] + [f"{mine[i]:.4g}"] + ratios
                lines.append("| " + " | ".join(cells) + " |")
            meds = [float(np.median(radii[c][np.isfinite(mine)])) for c in spec.controllers]
            omed = float(np.nanmedian(mine))
            cells = [rays.name or f"rays{r}", "median", "", f"{limit:g}", *[f"{m:.4g}" for m in meds], f"{omed:.4g}"]
            ok = np.isfinite(mine) & (mine > 0)
            cells += [f"{np.median(radii[c][ok] / mine[ok]):.2f}" for c in spec.controllers]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


EPILOG = """
The oracle asks, per initial state x0 and torque limit: is there an input signal |u| <= limit,
held constant over N intervals of a free final time T in [t_min, t_max], that brings the URDF
acrobot (the analytic model of acrobot_drake/nmpc/model.py, RK4 with substeps) to upright at
rest (x_N = 0, an equilibrium, so "then hold" is u = 0), with |q1|, |q2| <= --lost-angle at every
node (default 1 rad: the sweep's rule for a lost run, so its radii compare with the sweep's;
--lost-angle inf drops it)? SNOPT solves it (capped in major iterations and time per attempt)
from several initial guesses; a solution is accepted only when every interval's defect against
an independent DOP853 integration is <= --defect-tol. "not found (local)" means no attempt
converged: a local solver's verdict, not a proof that no trajectory exists.

Modes:
  --x0 Q1 Q1DOT Q2 Q2DOT     one state: prints the verdict (and writes a row with --out)
  --rays SPEC                bisection along the spec's rays (the sweep's rays section, the same
                             directions and bracket [0, max_radius]), at --torque-limits
  --grid [SPEC]              every cell of the spec's first grid (default: the sweep's default
                             21 x 9 sheared slice), at --torque-limits
  --table SWEEP_DIR          solves nothing: prints per ray the radii of a finished sweep's
                             controllers next to the oracle's of --out FILE.csv, and their ratios

--workers N (N >= 2) runs the rays or grid columns on a local Dask cluster of N processes (the
sweep's setup); the default runs them here, one after another, with progress on stderr.

Output (--out FILE.csv, one row per solve, appended and flushed as it goes; --resume continues a
file, skipping what it holds): section, group, i, j, step, torque_limit, radius, dir_*, x0_*,
verdict, reached, final_time_s, cost, solve_wall_s, solve_cpu_s, solver_status, attempts, guess,
max_defect, max_abs_u, max_abs_q, lost_angle, t_max. The sweep draws it over its figures:
python -m acrobot_drake.sweep --spec SPEC --out DIR --resume --oracle FILE.csv

Examples:
  python -m acrobot_drake.nmpc.oracle --x0 0.03 0 0 0 --torque-limit 3
  python -m acrobot_drake.nmpc.oracle --rays acrobot_drake/sweep/examples/rays-oracle.yaml \\
      --torque-limits 3,5 --out results/oracle/rays.csv
  python -m acrobot_drake.nmpc.oracle --grid --torque-limits 3 --out results/oracle/grid.csv
"""


def _limits(text: str) -> list[float]:
    try:
        values = [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ValueError(f"--torque-limits {text!r} must be comma-separated numbers (N*m)") from None
    if not values:
        raise ValueError(f"--torque-limits {text!r} is empty")
    return [check_limit(v) for v in values]


def parse_args(argv):
    p = argparse.ArgumentParser(
        prog="python -m acrobot_drake.nmpc.oracle",
        description="The trajectory-optimisation oracle: from which states can *any* controller "
        "bring the acrobot to upright under the torque limit?",
        epilog=EPILOG,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    mode = p.add_mutually_exclusive_group(required=True)
    mode.add_argument(
        "--x0", type=float, nargs=4, metavar=("Q1", "Q1DOT", "Q2", "Q2DOT"), help="one state (rad, rad/s)"
    )
    mode.add_argument("--rays", metavar="SPEC", help="a sweep spec with rays: bisect the oracle's radius on each")
    mode.add_argument("--grid", metavar="SPEC", nargs="?", const="", help="a sweep spec's first grid (default spec)")
    mode.add_argument("--table", metavar="SWEEP_DIR", help="compare a finished sweep's ray radii with --out's")
    p.add_argument(
        "--torque-limit",
        "--torque-limits",
        dest="limits",
        default="3",
        metavar="LIST",
        help="comma-separated motor limits, N*m (default 3)",
    )
    p.add_argument("--out", type=Path, metavar="FILE.csv", help="write the rows here (required for --rays, --grid)")
    p.add_argument("--resume", action="store_true", help="continue --out: skip the solves it already holds")
    p.add_argument(
        "--workers",
        type=int,
        default=1,
        metavar="N",
        help="N >= 2: rays / grid columns on a local Dask cluster of N processes (default 1: this process)",
    )
    p.add_argument("--bisection-steps", type=int, metavar="K", help="override the spec's bisection steps")
    p.add_argument("--max-radius", type=float, metavar="R", help="override the spec's bisection upper end")
    d = OracleConfig()
    p.add_argument("--lost-angle", type=float, default=d.lost_angle, help=f"|q| bound at nodes, rad ({d.lost_angle})")
    p.add_argument("--t-min", type=float, default=d.t_min, help=f"final time's lower end, s ({d.t_min})")
    p.add_argument("--t-max", type=float, default=d.t_max, help=f"final time's upper end, s ({d.t_max})")
    p.add_argument("--intervals", type=int, default=d.intervals, help=f"input intervals N ({d.intervals})")
    p.add_argument("--substeps", type=int, default=d.substeps, help=f"RK4 steps per interval ({d.substeps})")
    p.add_argument(
        "--terminal-radius",
        type=float,
        default=d.terminal_radius,
        help="0: x_N = 0 exactly (default, the measured setting); else |x_N| <= this (less robust: with the cost "
        "objective SNOPT can push T to t_min)",
    )
    p.add_argument("--objective", choices=("cost", "time"), default=d.objective, help="what SNOPT minimises (cost)")
    p.add_argument("--attempts", type=int, default=d.attempts, help=f"initial guesses per state ({d.attempts})")
    p.add_argument("--major-iterations", type=int, default=d.major_iterations, help="SNOPT major iteration cap")
    p.add_argument("--time-limit", type=float, default=d.time_limit, help="SNOPT time cap per attempt, s")
    p.add_argument("--defect-tol", type=float, default=d.defect_tol, help="accepted defect vs DOP853")
    p.add_argument("--seed", type=int, default=d.seed, help="seeds the random guesses")
    return p, p.parse_args(argv)


def main(argv=None) -> int:
    parser, args = parse_args(argv)
    try:
        limits = _limits(args.limits)
        config = OracleConfig(
            intervals=args.intervals,
            substeps=args.substeps,
            t_min=args.t_min,
            t_max=args.t_max,
            lost_angle=args.lost_angle,
            terminal_radius=args.terminal_radius,
            objective=args.objective,
            major_iterations=args.major_iterations,
            time_limit=args.time_limit,
            attempts=args.attempts,
            seed=args.seed,
            defect_tol=args.defect_tol,
        ).check()
        if args.x0 is not None:
            check_state(args.x0)
        elif args.out is None:
            raise ValueError("--rays, --grid and --table need --out FILE.csv")
        if args.table is not None:
            if not (Path(args.table) / "runs.parquet").is_file() or not args.out.is_file():
                raise ValueError(f"--table needs a finished sweep in {args.table!r} and an existing --out file")
            print(compare_table(args.table, args.out))
            return 0
        spec = None
        if args.rays is not None or args.grid is not None:
            from acrobot_drake.sweep.spec import SpecError, load_spec

            try:
                spec = load_spec(args.rays if args.rays is not None else (args.grid or None))
            except SpecError as e:
                raise ValueError(str(e)) from None
            if args.rays is not None and not spec.rays:
                raise ValueError(f"--rays {args.rays!r}: the spec has no rays")
            if args.grid is not None and not spec.grids:
                raise ValueError(f"--grid {args.grid!r}: the spec has no grid")
        if args.workers < 0:
            raise ValueError(f"--workers must be >= 0, got {args.workers}")
        for name in ("bisection_steps", "max_radius"):
            v = getattr(args, name)
            if v is not None and not v > 0:
                raise ValueError(f"--{name.replace('_', '-')} must be > 0, got {v!r}")
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    oracle = Oracle(config)
    writer = _Writer(args.out, args.resume) if args.out is not None else None
    try:
        if args.x0 is not None:
            for limit in limits:
                res = oracle.solve(args.x0, limit)
                print(
                    f"x0 = {list(args.x0)}, |u| <= {limit:g} N*m: {res.verdict}; T = {res.final_time:.3f} s, "
                    f"cost {res.cost:.4g}, {res.attempts} attempts ({res.guess}), SNOPT {res.status}, "
                    f"max defect {res.max_defect:.2g}, max |u| {res.max_abs_u:.3g} N*m, "
                    f"max |q| {res.max_abs_q:.3g} rad, "
                    f"{res.solve_cpu_s:.2f} s CPU, {res.solve_wall_s:.2f} s wall"
                )
                if writer is not None:
                    writer.write(_row(oracle, res, torque_limit=limit))
        elif args.rays is not None:
            summary = run_rays(oracle, spec, limits, writer, args.bisection_steps, args.max_radius, args.workers)
            print("group  ray  limit (N*m)  oracle radius  bracket upper end")
            for s in summary:
                upper = "max_radius" if s["upper"] is None else f"{s['upper']:.5g}"
                print(f"{s['group']:5d} {s['i']:4d} {s['torque_limit']:12g} {s['radius']:14.5g} {upper:>18}")
        else:
            rows = run_grid(oracle, spec, limits, writer, workers=args.workers)
            print(f"{sum(r['reached'] for r in rows)} of {len(rows)} cells reached")
    finally:
        if writer is not None:
            writer.close()
    if writer is not None:
        print(f"wrote {args.out}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
