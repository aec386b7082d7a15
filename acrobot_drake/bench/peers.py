"""Other tools' MPCs on the same QP, for ``python -m acrobot_drake.bench``.

Each peer states the same problem as :class:`acrobot_drake.qp.MpcProblem`
(N steps, stage cost x^T Q x + R u^2, terminal x_N^T S x_N, |u| <= u_max, the
discrete linear model) the way a user of that tool would write it, and is
built once. They are optional (``pip install -e ".[bench]"``); :func:`make_peers`
returns, for each, either the peer or the reason it cannot run here.
"""

from __future__ import annotations

import numpy as np

from acrobot_drake.design import Design


def _square_root(M: np.ndarray) -> np.ndarray:
    """L with L L^T = M for a symmetric PSD M (eigen-decomposition, so PSD is fine)."""
    w, V = np.linalg.eigh((M + M.T) / 2)
    return V * np.sqrt(np.clip(w, 0.0, None))


class CvxpyClarabelPeer:
    """cvxpy, parametrised in x0 (DPP: compiled once), solved by Clarabel at its defaults."""

    name = "cvxpy + Clarabel"

    def __init__(self, *, design: Design, horizon: int):
        import cvxpy as cp

        if "CLARABEL" not in cp.installed_solvers():
            raise ImportError("cvxpy has no Clarabel")
        N, n = int(horizon), 4
        Ad, Bd = design.model.Ad, design.model.Bd
        self._x0 = cp.Parameter(n)
        x = cp.Variable((N + 1, n))
        self._u = u = cp.Variable(N)
        constraints = [x[0] == self._x0, x[1:] == x[:-1] @ Ad.T + cp.reshape(u, (N, 1), order="F") @ Bd.T]
        if np.isfinite(design.torque_limit):
            constraints.append(cp.abs(u) <= design.torque_limit)
        cost = (
            cp.sum_squares(x[1:N] @ _square_root(design.Q))
            + cp.sum_squares(x[N] @ _square_root(design.S))
            + float(design.R[0, 0]) * cp.sum_squares(u)
        )
        self._problem = cp.Problem(cp.Minimize(cost), constraints)
        self._solver = cp.CLARABEL

    def solve(self, x0: np.ndarray) -> float | None:
        self._x0.value = np.asarray(x0, dtype=float)
        self._problem.solve(solver=self._solver)
        if self._problem.status != "optimal" or self._u.value is None:
            return None
        return float(self._u.value[0])


class DoMpcPeer:
    """do-mpc on a discrete linear model, its default NLP solver IPOPT (tol 1e-10)."""

    name = "do-mpc (IPOPT)"

    def __init__(self, *, design: Design, horizon: int):
        import contextlib
        import io
        import warnings

        with warnings.catch_warnings(), contextlib.redirect_stdout(io.StringIO()):
            warnings.simplefilter("ignore")
            import do_mpc

            model = do_mpc.model.Model("discrete")
            x = model.set_variable("_x", "x", (4, 1))
            u = model.set_variable("_u", "u", (1, 1))
            model.set_rhs("x", design.model.Ad @ x + design.model.Bd @ u)
            model.setup()
            mpc = do_mpc.controller.MPC(model)
            mpc.settings.n_horizon = int(horizon)
            mpc.settings.t_step = float(design.model.dt)
            mpc.settings.store_full_solution = False
            mpc.settings.nlpsol_opts = {"ipopt.print_level": 0, "ipopt.sb": "yes", "print_time": 0, "ipopt.tol": 1e-10}
            R = float(design.R[0, 0])
            mpc.set_objective(lterm=x.T @ design.Q @ x + R * u**2, mterm=x.T @ design.S @ x)
            mpc.set_rterm(u=0.0)
            if np.isfinite(design.torque_limit):
                mpc.bounds["lower", "_u", "u"] = -design.torque_limit
                mpc.bounds["upper", "_u", "u"] = design.torque_limit
            mpc.setup()
        self._mpc = mpc
        self._started = False

    def solve(self, x0: np.ndarray) -> float | None:
        import contextlib
        import io

        x0 = np.asarray(x0, dtype=float).reshape(4, 1)
        with contextlib.redirect_stdout(io.StringIO()):
            if not self._started:
                self._mpc.x0 = x0
                self._mpc.set_initial_guess()
                self._started = True
            u = self._mpc.make_step(x0)
        if not self._mpc.solver_stats.get("success", False):
            return None
        return float(np.asarray(u).ravel()[0])


#: The peers, in the order they are reported.
PEERS = (CvxpyClarabelPeer, DoMpcPeer)


def make_peers(*, design: Design, horizon: int) -> tuple[list, list[tuple[str, str]]]:
    """Builds every peer that can run here.

    Returns:
        (peers, skipped): the built peers, and (name, reason) for the others.
    """
    peers, skipped = [], []
    for cls in PEERS:
        try:
            peers.append(cls(design=design, horizon=horizon))
        except ImportError as e:
            skipped.append((cls.name, f"not installed ({e}); pip install -e '.[bench]'"))
        except Exception as e:  # A peer's own failure must not end the benchmark.
            skipped.append((cls.name, f"failed to build: {type(e).__name__}: {str(e).splitlines()[0][:200]}"))
    return peers, skipped
