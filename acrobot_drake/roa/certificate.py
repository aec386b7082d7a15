"""An SOS inner estimate of the clipped-LQR closed loop's region of attraction at the upright.

What is certified (public state x = [q1, q1dot, q2, q2dot], rad and rad/s):

    the set  Omega = {x : x^T P x <= rho}

with rho = min(rho_sos, rho_limit):

- rho_sos from Drake's ``RegionOfAttraction`` (SOS; solver pinned to SCS, never
  Drake's choice: CSDP ends the Python process here) for V = x^T P x on the
  continuous-time closed loop xdot = f(x, -K x), where f is the acrobot's
  dynamics from the symbolic MultibodyPlant's M, C, G and actuation matrix (the
  2x2 inverse by hand), Taylor-expanded to degree 3 about the upright (Drake
  1.51's RegionOfAttraction takes polynomial dynamics only). The SOS condition
  (x^T x)^d (V - rho) + lambda(x) Vdot(x) is SOS proves Vdot < 0 on {V < rho}
  minus the origin, for that polynomial model.
- rho_limit = torque_limit^2 / (K P^-1 K^T), the largest level on which
  |K x| <= torque_limit: inside Omega the clipped LQR never saturates, so it
  *is* the linear-feedback loop certified above, and Omega is invariant for
  the clipped LQR at that limit.

Approximations (stated, not proven away):
1. The model is the degree-3 Taylor polynomial of the true (trigonometric)
   dynamics; the remainder is O(|x|^5). :func:`check_vdot_true_dynamics`
   samples the true dynamics' Vdot on Omega as an independent check.
2. The LQR is the project's discrete design (K from the DARE at dt); the
   project's loop holds u = -K x_k for dt seconds, while the certificate treats
   u = -K x(t) as continuous. The held-input sampled loop is validated by
   simulation (:func:`validate_boundary`), not certified.

The result is pure data (:class:`Certificate`, YAML/JSON via ``to_dict``), a pure
function of (Q, R, dt, torque_limit, candidate); :func:`certify` memoises it
in-process so callers pay the SOS once.
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time

import numpy as np

#: Taylor degree of the polynomial model.
TAYLOR_DEGREE = 3
#: Lyapunov candidates: "dare" (V = x^T S x, S the DARE solution of the design) or
#: "lyapunov" (P solving (A - B K)^T P + P (A - B K) = -I, continuous closed loop).
#: Measured here (drake 1.51.1, SCS 3.2.11, default Q, R = 1, dt = 0.01): "dare" solves in 4-8 s,
#: rho_sos = 34.59, volume 0.0048 (rho_limit binds below 2.41 N*m); "lyapunov" took 409-639 s and
#: SCS reported "solved inaccurate" (rho_sos = 0.1768; at 5 N*m rho_limit = 0.1252 binds, volume
#: 0.0176). RegionOfAttraction does not expose the solver status, so the "lyapunov" level is
#: unverified: use "dare" (the default) unless the level is checked otherwise.
CANDIDATES: tuple[str, ...] = ("dare", "lyapunov")
#: Unit 4-ball volume, pi^2 / 2.
_UNIT_BALL_4 = math.pi**2 / 2.0


@dataclasses.dataclass(frozen=True)
class Certificate:
    """A certified sublevel set {x^T P x <= rho} of the clipped LQR (plain data).

    Attributes:
        P: (4, 4) nested lists, public order; V = x^T P x (units of P: per rad^2 etc.).
        rho: the certified level, min(rho_sos, rho_limit).
        rho_sos: the SOS level for the unsaturated loop (Drake's RegionOfAttraction, SCS).
        rho_limit: torque_limit^2 / (K P^-1 K^T); inf without a limit.
        torque_limit: N*m.
        K: (4,) the LQR gain, u = -K x, N*m per unit state.
        dt: the design's period, s (K is the DARE gain at dt).
        candidate: which P ("dare" or "lyapunov").
        taylor_degree: degree of the polynomial model.
        solver: the SOS solver ("SCS").
        volume: 4-volume of the set, rad^2 (rad/s)^2: (pi^2 / 2) rho^2 / sqrt(det P).
        solve_time_s: wall time of the SOS solve (measured; noisy on a shared machine).
    """

    P: list
    rho: float
    rho_sos: float
    rho_limit: float
    torque_limit: float
    K: list
    dt: float
    candidate: str
    taylor_degree: int
    solver: str
    volume: float
    solve_time_s: float

    @property
    def P_array(self) -> np.ndarray:
        return np.asarray(self.P, dtype=float)

    @property
    def K_array(self) -> np.ndarray:
        return np.asarray(self.K, dtype=float)

    @property
    def limit_binds(self) -> bool:
        """True when the torque limit, not the SOS, sets rho."""
        return self.rho_limit < self.rho_sos

    def level(self, x) -> float:
        """x^T P x of a public state (angles wrapped to [-pi, pi] first)."""
        x = _wrap(np.asarray(x, dtype=float))
        return float(x @ self.P_array @ x)

    def contains(self, x) -> bool:
        """Whether the (wrapped) public state x (4,) is in the certified set."""
        return self.level(x) <= self.rho

    def to_dict(self) -> dict:
        """Plain floats and lists (json.dumps / yaml.safe_dump-able)."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict) -> Certificate:
        return cls(**data)


def _wrap(x: np.ndarray) -> np.ndarray:
    x = np.array(x, dtype=float, copy=True)
    for i in (0, 2):
        x[..., i] -= 2.0 * np.pi * np.round(x[..., i] / (2.0 * np.pi))
    return x


def ellipsoid_volume(P: np.ndarray, rho: float) -> float:
    """4-volume of {x^T P x <= rho}: (pi^2 / 2) rho^2 / sqrt(det P)."""
    return float(_UNIT_BALL_4 * rho**2 / math.sqrt(np.linalg.det(P)))


def limit_level(P: np.ndarray, K: np.ndarray, torque_limit: float) -> float:
    """The largest rho with |K x| <= torque_limit on {x^T P x <= rho}: limit^2 / (K P^-1 K^T)."""
    if not math.isfinite(torque_limit):
        return math.inf
    K = np.asarray(K, dtype=float).reshape(1, -1)
    return float(torque_limit**2 / (K @ np.linalg.solve(P, K.T))[0, 0])


def polynomial_closed_loop(K: np.ndarray, x_vars=None, *, degree: int = TAYLOR_DEGREE):
    """The degree-``degree`` Taylor model of xdot = f(x, -K x) at the upright, public order.

    Built from the symbolic URDF plant (``MultibodyPlant<Expression>``): M from
    ``CalcMassMatrix``, C qdot from ``CalcBiasTerm``, tau_g from
    ``CalcGravityGeneralizedForces``, B from ``MakeActuationMatrix``. Each
    entry is Taylor-expanded separately, then qddot = adj(M) (B u - C qdot + tau_g) / det M
    is formed with 1/det M as its series, truncating every product at
    ``degree`` (the same polynomial as expanding f whole, far faster).

    Args:
        K: (4,) or (1, 4) gain, public order, u = -K x.
        x_vars: four symbolic Variables (public order) or None to make them.

    Returns:
        (x_vars, f): f a (4,) array of symbolic Expressions, polynomial in x_vars.
    """
    from pydrake.symbolic import MakeVectorVariable, Polynomial, TaylorExpand

    from acrobot_drake.plant import make_plant

    if x_vars is None:
        x_vars = MakeVectorVariable(4, "x")
    K = np.asarray(K, dtype=float).ravel()
    plant = make_plant().ToSymbolic()
    context = plant.CreateDefaultContext()
    # Drake's order [q1, q2, v1, v2]; the public x = [q1, q1dot, q2, q2dot].
    plant.SetPositions(context, np.array([x_vars[0], x_vars[2]]))
    plant.SetVelocities(context, np.array([x_vars[1], x_vars[3]]))
    M = plant.CalcMassMatrix(context)
    Cv = plant.CalcBiasTerm(context)
    tau_g = plant.CalcGravityGeneralizedForces(context)
    B = np.array([_constant(b) for b in plant.MakeActuationMatrix()[:, 0]])
    origin = {v: 0.0 for v in x_vars}

    def truncate(p):
        out = Polynomial()
        for monomial, coefficient in p.monomial_to_coefficient_map().items():
            if monomial.total_degree() <= degree:
                out.AddProduct(coefficient, monomial)
        return out

    def taylor(e):
        return Polynomial(TaylorExpand(_expression(e), origin, degree), x_vars)

    Mp = [[taylor(M[i, j]) for j in range(2)] for i in range(2)]
    u = Polynomial(_linear_form(-K, x_vars), x_vars)
    rhs = [u * B[i] - taylor(Cv[i]) + taylor(tau_g[i]) for i in range(2)]
    det = truncate(Mp[0][0] * Mp[1][1] - Mp[0][1] * Mp[1][0])
    d0 = det.Evaluate(origin)
    e = (det - d0) * (1.0 / d0)
    # 1/det = (1/d0) sum_k (-e)^k; e has no constant term, so k <= degree suffices.
    series, power = Polynomial(1.0), Polynomial(1.0)
    for k in range(1, degree + 1):
        power = truncate(power * e)
        series = series + power * ((-1.0) ** k)
    inv_det = truncate(series * (1.0 / d0))
    adj = [[Mp[1][1], Mp[0][1] * -1.0], [Mp[1][0] * -1.0, Mp[0][0]]]
    qdd = [truncate(inv_det * truncate(adj[i][0] * rhs[0] + adj[i][1] * rhs[1])) for i in range(2)]
    f = np.array([_expression(x_vars[1]), qdd[0].ToExpression(), _expression(x_vars[3]), qdd[1].ToExpression()])
    return x_vars, f


def _expression(value):
    """A symbolic Expression from an Expression, Variable or float."""
    from pydrake.symbolic import Expression

    return value if isinstance(value, Expression) else Expression(value)


def _linear_form(c: np.ndarray, x):
    """c^T x as a symbolic Expression (numpy's object matmul warns on Variables)."""
    from pydrake.symbolic import Expression

    total = Expression(0.0)
    for ci, xi in zip(c, x, strict=True):
        total += float(ci) * xi
    return total


def _quadratic_form(P: np.ndarray, x):
    """x^T P x as a symbolic Expression (numpy's object matmul warns on Variables)."""
    from pydrake.symbolic import Expression

    total = Expression(0.0)
    for i in range(len(x)):
        for j in range(len(x)):
            total += float(P[i, j]) * x[i] * x[j]
    return total


def _constant(value) -> float:
    """A float from a constant symbolic Expression (or a float)."""
    return float(value.Evaluate()) if hasattr(value, "Evaluate") else float(value)


def sos_level(P: np.ndarray, K: np.ndarray) -> tuple[float, float]:
    """rho_sos for V = x^T P x on the degree-3 model of the loop u = -K x (Drake's RegionOfAttraction, SCS).

    Returns:
        (rho_sos, wall time of the solve in s).
    """
    from pydrake.solvers import ScsSolver
    from pydrake.systems.analysis import RegionOfAttraction, RegionOfAttractionOptions
    from pydrake.systems.primitives import SymbolicVectorSystem

    if not ScsSolver().available():
        raise RuntimeError("SCS is not available in this Drake build; the certificate never lets Drake pick a solver")
    P = np.asarray(P, dtype=float)
    # V is passed unscaled: scaling P to a unit largest entry made SCS take minutes instead of seconds
    # for the DARE candidate here (measured once; SCS's progress depends on the problem's scaling).
    scale = 1.0
    Pn = P
    x, f = polynomial_closed_loop(K)
    system = SymbolicVectorSystem(state=x, dynamics=f)
    options = RegionOfAttractionOptions()
    options.lyapunov_candidate = _quadratic_form(Pn, x)
    options.state_variables = x
    options.solver_id = ScsSolver.id()
    start = time.perf_counter()
    V = RegionOfAttraction(system=system, context=system.CreateDefaultContext(), options=options)
    elapsed = time.perf_counter() - start
    # Drake returns V / rho_n, so that the region is {V_returned <= 1}. Read rho_n off at a unit-V point.
    eigenvalues, vectors = np.linalg.eigh(Pn)
    probe = vectors[:, 0] / math.sqrt(eigenvalues[0])
    returned = float(V.Evaluate(dict(zip(x, probe, strict=True))))
    if not (returned > 0 and math.isfinite(returned)):
        raise RuntimeError(f"RegionOfAttraction returned a V that is {returned!r} at a point with x'Px = 1")
    return scale / returned, elapsed


def lyapunov_candidate(candidate: str, *, A: np.ndarray, B: np.ndarray, K: np.ndarray, S: np.ndarray) -> np.ndarray:
    """The P of a candidate: S itself ("dare") or the continuous closed loop's Lyapunov solution ("lyapunov")."""
    if candidate == "dare":
        return np.asarray(S, dtype=float)
    if candidate == "lyapunov":
        from pydrake.math import RealContinuousLyapunovEquation

        A_cl = np.asarray(A) - np.asarray(B) @ np.asarray(K).reshape(1, -1)
        return np.asarray(RealContinuousLyapunovEquation(A_cl, np.eye(4)))
    raise ValueError(f"unknown Lyapunov candidate {candidate!r}; choose from {', '.join(CANDIDATES)}")


def certify_design(
    *,
    A: np.ndarray,
    B: np.ndarray,
    K: np.ndarray,
    S: np.ndarray,
    dt: float,
    torque_limit: float,
    candidate: str,
    rho_sos: float | None = None,
    solve_time_s: float = 0.0,
) -> Certificate:
    """The certificate from plain arrays (public order): continuous A (4, 4), B (4, 1), K (1, 4), S (4, 4).

    Args:
        rho_sos: a level already computed for the same (K, P) (then no SOS is solved), or None.
    """
    K = np.asarray(K, dtype=float).reshape(1, 4)
    P = lyapunov_candidate(candidate, A=A, B=B, K=K, S=S)
    A_cl = np.asarray(A) - np.asarray(B) @ K
    if np.linalg.eigvals(A_cl).real.max() >= 0:
        raise ValueError("u = -K x does not stabilise the continuous linearisation; nothing to certify")
    if rho_sos is None:
        rho_sos, solve_time_s = sos_level(P, K)
    rho_limit = limit_level(P, K, torque_limit)
    rho = min(rho_sos, rho_limit)
    return Certificate(
        P=P.tolist(),
        rho=float(rho),
        rho_sos=float(rho_sos),
        rho_limit=float(rho_limit),
        torque_limit=float(torque_limit),
        K=K.ravel().tolist(),
        dt=float(dt),
        candidate=candidate,
        taylor_degree=TAYLOR_DEGREE,
        solver="SCS",
        volume=ellipsoid_volume(P, rho),
        solve_time_s=float(solve_time_s),
    )


@functools.lru_cache(maxsize=32)
def _design(Q: tuple, R: float, dt: float):
    from acrobot_drake.design import design_for
    from acrobot_drake.scenario import Scenario

    return design_for(Scenario(Q=[list(row) for row in Q], R=R, dt=dt))


@functools.lru_cache(maxsize=32)
def _sos_cached(Q: tuple, R: float, dt: float, candidate: str) -> tuple[float, float]:
    # The SOS level depends on (K, P) only, i.e. on (Q, R, dt, candidate), not on the torque limit.
    design = _design(Q, R, dt)
    P = lyapunov_candidate(candidate, A=design.model.A, B=design.model.B, K=design.K, S=design.S)
    return sos_level(P, design.K)


@functools.lru_cache(maxsize=64)
def _certify_cached(Q: tuple, R: float, dt: float, torque_limit: float, candidate: str) -> Certificate:
    design = _design(Q, R, dt)
    rho_sos, elapsed = _sos_cached(Q, R, dt, candidate)
    return certify_design(
        A=design.model.A,
        B=design.model.B,
        K=design.K,
        S=design.S,
        dt=dt,
        torque_limit=torque_limit,
        candidate=candidate,
        rho_sos=rho_sos,
        solve_time_s=elapsed,
    )


def certify(scenario, *, candidate: str = "dare") -> Certificate:
    """The certificate for a scenario's LQR (its Q, R, dt) and torque limit, memoised in-process.

    The SOS runs once per (Q, R, dt, candidate) and is shared by every torque limit; later
    calls with the same (Q, R, dt, torque_limit, candidate) return the same object.
    """
    if candidate not in CANDIDATES:
        raise ValueError(f"unknown Lyapunov candidate {candidate!r}; choose from {', '.join(CANDIDATES)}")
    Q = tuple(tuple(float(v) for v in row) for row in scenario.Q)
    return _certify_cached(Q, float(scenario.R), float(scenario.dt), float(scenario.torque_limit), candidate)


def boundary_samples(certificate: Certificate, count: int, *, seed: int = 0, scale: float = 1.0) -> np.ndarray:
    """``count`` states uniformly distributed in direction on {x^T P x = scale * rho}, (count, 4)."""
    rng = np.random.default_rng(seed)
    P = certificate.P_array
    L = np.linalg.cholesky(P)  # P = L L^T; x = L^-T z with |z|^2 = scale * rho
    z = rng.normal(size=(count, 4))
    z *= math.sqrt(scale * certificate.rho) / np.linalg.norm(z, axis=1, keepdims=True)
    return np.linalg.solve(L.T, z.T).T


def check_vdot_true_dynamics(certificate: Certificate, count: int = 2000, *, seed: int = 1) -> float:
    """max over samples in the set of Vdot / V for the TRUE (trigonometric) continuous dynamics, u = -K x.

    Samples ``count`` points on each of the levels rho * {1, 0.5, 0.1, 0.01} (Vdot/V
    is scale-free near the origin). Negative means Vdot < 0 at every sample: a
    sampled, independent check of the polynomial certificate against the model
    it approximates. Uses the closed-form model of :mod:`acrobot_drake.swingup.energy`.
    """
    from acrobot_drake.swingup.energy import model_from_urdf

    model = model_from_urdf()
    P, K = certificate.P_array, certificate.K_array
    worst = -math.inf
    for level_scale in (1.0, 0.5, 0.1, 0.01):
        for x in boundary_samples(certificate, count, seed=seed, scale=level_scale):
            u = -float(K @ x)
            xdot = np.array(model.derivative(x, u))
            worst = max(worst, float(2.0 * x @ P @ xdot) / float(x @ P @ x))
    return worst


@dataclasses.dataclass(frozen=True)
class BoundaryValidation:
    """Closed-loop runs of the clipped LQR from states on the certified set's boundary.

    Attributes:
        count: runs. balanced: runs balanced by ``acrobot_drake.metrics.balanced``.
        max_level_ratio: max over runs and steps of x_k^T P x_k / rho (<= 1: the runs stayed in the set).
        max_abs_u: max |u| over all runs, N*m (<= the limit; < it: never saturated).
        max_final_norm: max ||x(T)||, mixed rad and rad/s.
    """

    count: int
    balanced: int
    max_level_ratio: float
    max_abs_u: float
    max_final_norm: float

    @property
    def share_balanced(self) -> float:
        return self.balanced / self.count


def validate_boundary(
    certificate: Certificate, scenario, *, count: int = 20, seed: int = 0, duration: float = 5.0, scale: float = 1.0
) -> BoundaryValidation:
    """Runs the project's closed loop (Drake diagram, controller ``lqr``) from ``count`` states on
    {x^T P x = scale * rho}; scenario supplies Q, R, dt and the motor's torque limit (its x0 is replaced)."""
    from acrobot_drake.controllers import make_controller
    from acrobot_drake.design import design_for
    from acrobot_drake.loop import simulate
    from acrobot_drake.results.metrics import balanced

    P = certificate.P_array
    design = design_for(scenario)
    runs = dataclasses.replace(scenario, controllers=["lqr"], duration=duration)
    n_ok, worst_level, worst_u, worst_final = 0, 0.0, 0.0, 0.0
    for x0 in boundary_samples(certificate, count, seed=seed, scale=scale):
        run_scenario = dataclasses.replace(runs, x0=[float(v) for v in x0])
        trajectory = simulate(
            scenario=run_scenario, controller=make_controller("lqr", design=design, scenario=run_scenario)
        )
        n_ok += balanced(trajectory, dt=scenario.dt)
        levels = np.einsum("ki,ij,kj->k", trajectory.x, P, trajectory.x)
        worst_level = max(worst_level, float(levels.max()) / certificate.rho)
        worst_u = max(worst_u, float(np.abs(trajectory.u).max()))
        worst_final = max(worst_final, float(np.linalg.norm(trajectory.x_final)))
    return BoundaryValidation(
        count=count, balanced=n_ok, max_level_ratio=worst_level, max_abs_u=worst_u, max_final_norm=worst_final
    )
