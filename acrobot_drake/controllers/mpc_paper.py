"""``mpc_paper``: the paper's MPC (its section 3.2), implemented as written.

Prediction over n = np = nc steps with output matrix C = I::

    Y = F x_k + G U,   F = [C Ad; C Ad^2; ...; C Ad^n],
    G[i, j] = C Ad^(i-j) Bd for j <= i (lower block Toeplitz), else 0,
    P(U) = (Rref - Y)^T Qbar (Rref - Y) + U^T Wbar U,  Rref = 0,
    grad P = -2 G^T Qbar (Rref - F x) + 2 (G^T Qbar G + Wbar) U,
    H = 2 (G^T Qbar G + Wbar),

with Qbar = blockdiag(Q, ..., Q) and Wbar = W I. Newton-Raphson from the
previous U, ``U <- U - H^-1 grad P``, until ``||grad P||^2 < epsilon`` or the
iteration cap; the first element of U is applied (receding horizon). There is
no terminal cost and no constraint; the applied torque is clipped to the
scenario's torque limit (the motor), like the LQR's.

P is quadratic, so one Newton step reaches the minimiser and the unconstrained
MPC is a fixed linear gain; further steps only refine rounding. H is badly
conditioned at n = 200 (cond ~ 1e10 or more for this unstable plant), so it is
Cholesky-factorised once and solved with, never inverted.
"""

import dataclasses

import numpy as np
import scipy.linalg

from acrobot_drake.checks import check_int, check_positive
from acrobot_drake.controllers.base import ControllerKind, DiscreteController, Step
from acrobot_drake.design import Design


def prediction_matrices(Ad: np.ndarray, Bd: np.ndarray, horizon: int, C: np.ndarray | None = None):
    """The paper's condensed prediction ``Y = F x + G U``.

    Args:
        Ad: (n, n), Bd: (n, 1) discrete model. horizon: number of steps N.
        C: (p, n) output matrix; defaults to the identity (the paper's choice here).

    Returns:
        (F, G): F (N p, n) stacks C Ad^i for i = 1..N; G (N p, N) holds
        C Ad^(i-j) Bd in block row i, column j, for j <= i.
    """
    n = Ad.shape[0]
    C = np.eye(n) if C is None else C
    p = C.shape[0]
    N = int(horizon)
    F = np.zeros((N * p, n))
    markov = np.zeros((N, p))  # markov[i] = C Ad^i Bd
    power = np.eye(n)
    for i in range(N):
        markov[i] = (C @ power @ Bd).ravel()
        power = power @ Ad
        F[i * p : (i + 1) * p] = C @ power
    G = np.zeros((N * p, N))
    for i in range(N):
        for j in range(i + 1):
            G[i * p : (i + 1) * p, j] = markov[i - j]
    return F, G


class PaperMpc:
    """The condensed quadratic programme and its Newton-Raphson solution.

    Attributes:
        F, G: prediction matrices (see :func:`prediction_matrices`).
        H: (N, N) Hessian 2 (G^T Qbar G + W I).
    """

    def __init__(self, *, design: Design, horizon: int, W: float, newton_tolerance: float, newton_max_iterations: int):
        """
        Args:
            design: linear model and Q (the output weight, C = I).
            horizon: n >= 1 steps.
            W: input weight, 1/(N*m)^2, > 0.
            newton_tolerance: epsilon on ||grad P||^2.
            newton_max_iterations: iteration cap j >= 1.
        """
        if horizon < 1:
            raise ValueError(f"horizon must be >= 1, got {horizon!r}")
        if not W > 0:
            raise ValueError(f"W must be > 0, got {W!r}")
        self.horizon = N = int(horizon)
        self.F, self.G = prediction_matrices(design.model.Ad, design.model.Bd, N)
        Qbar = np.kron(np.eye(N), design.Q)
        GtQ = self.G.T @ Qbar
        self.H = 2.0 * (GtQ @ self.G + W * np.eye(N))
        # grad P = L x + H U with L = 2 G^T Qbar F (Rref = 0).
        self._L = 2.0 * GtQ @ self.F
        try:
            self._chol = scipy.linalg.cho_factor(self.H, lower=True)
        except np.linalg.LinAlgError:
            raise ValueError(
                f"mpc_paper: the condensed Hessian H is not numerically positive definite at "
                f"horizon {N} with W = {W!r} (cond(H) = {np.linalg.cond(self.H):.3g}); "
                f"use a shorter horizon or a larger W"
            ) from None
        self._tolerance = float(newton_tolerance)
        self._max_iterations = int(newton_max_iterations)
        self.last_iterations = 0

    def linear_gain(self) -> np.ndarray:
        """The fixed gain K_mpc (1, 4) of the unconstrained MPC: u_0 = -K_mpc x.

        The first row of H^-1 L, with grad P = L x + H U; what the Newton
        iteration converges to in one step, for every x.
        """
        return scipy.linalg.cho_solve(self._chol, self._L)[:1]

    def gradient(self, x: np.ndarray, U: np.ndarray) -> np.ndarray:
        """grad P at (x, U), shape (N,)."""
        return self._L @ x + self.H @ U

    def solve(self, x: np.ndarray, U_start: np.ndarray) -> np.ndarray:
        """Newton-Raphson from ``U_start`` (N,) for the public state x (4,).

        Returns:
            U (N,), N*m. The number of iterations taken is in ``last_iterations``.
        """
        U = np.array(U_start, dtype=float, copy=True)
        for i in range(self._max_iterations):
            grad = self.gradient(x, U)
            if float(grad @ grad) < self._tolerance:
                self.last_iterations = i
                return U
            U -= scipy.linalg.cho_solve(self._chol, grad)
        self.last_iterations = self._max_iterations
        return U


def unconstrained_gain(design: Design, *, horizon: int, W: float) -> np.ndarray:
    """The paper MPC's fixed gain K_mpc (1, 4), u_0 = -K_mpc x, for weight W.

    Raises:
        ValueError: H is not numerically positive definite at this horizon.
    """
    return PaperMpc(design=design, horizon=horizon, W=W, newton_tolerance=1.0, newton_max_iterations=1).linear_gain()


@dataclasses.dataclass
class PaperMpcConfig:
    """The paper's own MPC (its section 3.2).

    Condensed prediction ``Y = F x + G U`` with output matrix C = I, cost
    ``Y^T Qbar Y + W U^T U`` with Qbar = blockdiag(Q, ..., Q) (the scenario's Q), no
    terminal cost, minimised by Newton-Raphson from the previous U.

    Attributes:
        horizon: n = np = nc, in control steps.
        W: input weight, in 1/(N*m)^2. The paper says "the same parameters" as
            the LQR, but W = R = 1 makes this MPC unstable on the Spong
            parameters (closed-loop spectral radius > 1); the default 0.01 is
            the value chosen here (docs/reproduction.md).
        newton_tolerance: stop when ||grad P||^2 < this (the paper's epsilon,
            unstated there), in (cost per N*m)^2. P is quadratic, so one
            Newton step leaves only rounding in grad P (cond(H) ~ 4e11 here);
            1e-8 stops after that step, a much smaller value runs to the cap.
        newton_max_iterations: the paper's iteration cap j.
    """

    horizon: int = 200
    W: float = 0.01
    newton_tolerance: float = 1e-8
    newton_max_iterations: int = 10


class PaperMpcController(DiscreteController):
    """The paper's MPC as a controller; the previous U is discrete state.

    Ports as every :class:`~acrobot_drake.controllers.base.DiscreteController`.
    Fallback policy: a non-finite Newton result applies the saturated LQR of
    the same design and raises ``fallback`` (the previous U is kept).
    """

    solves_optimisation = True

    def __init__(
        self, *, design: Design, dt: float, horizon: int, W: float, newton_tolerance: float, newton_max_iterations: int
    ):
        super().__init__(dt=dt)
        self._design = design
        self._mpc = PaperMpc(
            design=design,
            horizon=horizon,
            W=W,
            newton_tolerance=newton_tolerance,
            newton_max_iterations=newton_max_iterations,
        )
        # The paper starts each Newton run from "the previously used control
        # signal"; with none yet, from U = 0.
        self._previous_U = self.DeclareDiscreteState(self._mpc.horizon)

    @property
    def mpc(self) -> PaperMpc:
        return self._mpc

    def _compute(self, context, x, discrete_state) -> Step:
        U_start = context.get_discrete_state(self._previous_U).get_value()
        U = self._mpc.solve(x, U_start)
        if not np.all(np.isfinite(U)):
            return Step(self._design.saturated_lqr(x), fallback=True)
        discrete_state.get_mutable_vector(self._previous_U).SetFromVector(U)
        limit = self._design.torque_limit
        return Step(float(np.clip(U[0], -limit, limit)))


def _build(config: PaperMpcConfig, *, design: Design, scenario) -> PaperMpcController:
    return PaperMpcController(
        design=design,
        dt=scenario.dt,
        horizon=config.horizon,
        W=config.W,
        newton_tolerance=config.newton_tolerance,
        newton_max_iterations=config.newton_max_iterations,
    )


def _validate(config: PaperMpcConfig, *, scenario, label: str) -> None:
    check_int(config.horizon, f"{label}.horizon", minimum=1)
    check_positive(config.W, f"{label}.W")
    check_positive(config.newton_tolerance, f"{label}.newton_tolerance")
    check_int(config.newton_max_iterations, f"{label}.newton_max_iterations", minimum=1)


def _describe(config: PaperMpcConfig, *, design: Design, scenario) -> str:
    rho = design.spectral_radius(unconstrained_gain(design, horizon=config.horizon, W=config.W))
    line = f"horizon {config.horizon}, C = I, no terminal cost, W = {config.W:g}: spectral radius {rho:.4f}."
    if config.W != scenario.R:
        try:
            rho_same = design.spectral_radius(unconstrained_gain(design, horizon=config.horizon, W=float(scenario.R)))
        except ValueError:
            return line
        line += f" With W = R = {scenario.R:g} (the paper's 'same parameters') it would be {rho_same:.4f}"
        line += " (unstable)." if rho_same >= 1.0 else "."
    return line


def memory_bytes(horizon: int) -> float:
    """Bytes of the dense matrices :class:`PaperMpc` builds at a horizon N:
    F (4N, 4), G (4N, N), Qbar (4N, 4N), G^T Qbar (N, 4N), H and its Cholesky
    factor (N, N) each, 8 bytes a float."""
    N = int(horizon)
    return 8.0 * (16 * N + 4 * N * N + 16 * N * N + 4 * N * N + 2 * N * N)


KIND = ControllerKind(
    name="mpc_paper",
    config=PaperMpcConfig,
    build=_build,
    description="the paper's MPC: condensed F, G, C = I, no terminal cost, Newton-Raphson, weight W",
    validate=_validate,
    describe=_describe,
    color="tab:green",
    linestyle="-.",
    memory_bytes=lambda config, *, scenario: memory_bytes(config.horizon),
)
