"""The reference solve of the MPC QP: tight Clarabel, then an exact polish.

Independent of the pre-stabilised variables and of the active-set method, so
the tests and the benchmark check the production formulation against it.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
from scipy.sparse.linalg import spsolve

from acrobot_drake.design import Design
from acrobot_drake.qp.sparse import MpcProblem


class ReferenceMpcProblem:
    """The reference solve of the sparse QP, for the benchmark and the tests.

    Clarabel at 1e-12 tolerances on the sparse (x, u) program still leaves
    up to ~1e-6 N*m (5e-7 on the benchmark's states, which it reports) in a
    plan whose constraint is barely active (and at some states
    stops with InsufficientProgress: then Clarabel at its defaults is used).
    So its active set (steps within 1e-5, else 1e-4, N*m of the limit) is then
    polished: the (x, u) program
    with those inputs fixed at the limit is an equality-constrained QP, solved
    exactly by a sparse LU of its KKT matrix (SciPy, independent of Drake and
    of the pre-stabilised variables), and kept only if it satisfies the full
    QP's KKT conditions (every |u_k| <= limit, every fixed step's multiplier
    of the right sign). Otherwise Clarabel's plan is returned as it is;
    ``last_polished`` says which.
    """

    def __init__(
        self,
        *,
        design: Design,
        horizon: int,
        terminal_cost: str = "dare",
        tight_first: bool = True,
        max_iterations: int | None = None,
    ):
        """
        Args:
            design, horizon, terminal_cost: as :class:`MpcProblem`.
            tight_first: try Clarabel at 1e-12 before its defaults (the
                reference); False starts from the defaults and relies on the
                polish alone (the active-set MPC's faster safeguard).
            max_iterations: Clarabel's iteration cap for both solves (its default if None).
        """
        self._clarabel = (
            MpcProblem(
                design=design, horizon=horizon, terminal_cost=terminal_cost, tight=True, max_iterations=max_iterations
            )
            if tight_first
            else None
        )
        self._default = MpcProblem(
            design=design, horizon=horizon, terminal_cost=terminal_cost, max_iterations=max_iterations
        )
        N, n = int(horizon), design.model.Ad.shape[0]
        Ad, Bd, Q = design.model.Ad, design.model.Bd, design.Q
        terminal = design.S if terminal_cost == "dare" else Q
        self._N, self._n, self._Ad = N, n, Ad
        self._limit = float(design.torque_limit)
        # z = [x_1 .. x_N, u_0 .. u_{N-1}]; cost z^T H z / 2 with H = 2 blockdiag(Q.., P, R I).
        self._H = sp.block_diag([2.0 * Q] * (N - 1) + [2.0 * terminal, 2.0 * float(design.R[0, 0]) * sp.eye(N)])
        rows = []
        for k in range(N):  # x_{k+1} - Ad x_k - Bd u_k = (Ad x0 if k == 0)
            block_x = sp.lil_matrix((n, N * n))
            block_x[:, k * n : (k + 1) * n] = np.eye(n)
            if k > 0:
                block_x[:, (k - 1) * n : k * n] = -Ad
            block_u = sp.lil_matrix((n, N))
            block_u[:, k] = -Bd
            rows.append(sp.hstack([block_x, block_u]))
        self._dynamics = sp.vstack(rows).tocsr()
        self.last_polished = False
        self.last_unpolished: np.ndarray | None = None
        self.last_status = ""

    def solve(self, x0: np.ndarray) -> np.ndarray | None:
        """Solves from the public state x0 (4,).

        Returns:
            The plan U (N,) in N*m (polished if ``last_polished``), or None if
            Clarabel failed; ``last_unpolished`` keeps Clarabel's own plan.
        """
        x0 = np.asarray(x0, dtype=float)
        U = None
        if self._clarabel is not None:
            U = self._clarabel.solve(x0)
            self.last_status = self._clarabel.last_status
        if U is None:
            U = self._default.solve(x0)
            tight = f"tight: {self.last_status}; " if self._clarabel is not None else ""
            self.last_status = f"{tight}default: {self._default.last_status}"
        self.last_polished = False
        self.last_unpolished = U
        if U is None or not np.isfinite(self._limit):
            return U
        for threshold in (1e-5, 1e-4):
            polished = self._polish(x0, np.flatnonzero(np.abs(U) >= self._limit - threshold), np.sign(U))
            if polished is not None:
                self.last_polished = True
                return polished
        return U

    def _polish(self, x0: np.ndarray, fixed: np.ndarray, sign: np.ndarray) -> np.ndarray | None:
        """The exact minimiser with ``fixed`` steps at the limit, if it passes the KKT checks."""
        N, n, limit = self._N, self._n, self._limit
        signs = sign[fixed]
        fix = sp.csr_matrix(
            (np.ones(fixed.size), (np.arange(fixed.size), N * n + fixed)), shape=(fixed.size, N * n + N)
        )
        A = sp.vstack([self._dynamics, fix]).tocsc()
        b = np.concatenate([self._Ad @ x0, np.zeros(n * (N - 1)), signs * limit])
        kkt = sp.bmat([[self._H, A.T], [A, None]]).tocsc()
        solution = spsolve(kkt, np.concatenate([np.zeros(N * n + N), b]))
        z, multipliers = solution[: N * n + N], solution[N * n + N :]
        polished = z[N * n :]
        # Stationarity H z + A^T nu = 0: a step fixed at +limit needs nu >= 0
        # (its bound pushes u down), at -limit nu <= 0.
        nu = multipliers[n * N :]
        tol = 1e-9 * max(1.0, float(np.abs(nu).max()) if nu.size else 1.0)
        if np.all(np.isfinite(polished)) and np.abs(polished).max() <= limit + 1e-9 and np.all(nu * signs >= -tol):
            return polished
        return None
