"""Real-time-iteration NMPC: one Gauss-Newton SQP step per control step, its QP solved exactly.

**The NLP** (public order, x in rad and rad/s, u in N*m), over the grid t_0 = 0, t_1 = dt,
t_k = dt + (k - 1) h (the first interval is the control period dt, the others h)::

    minimise   sum_{k<N} w_k (x_k^T Q x_k + R u_k^2) + x_N^T P x_N
    subject to x_0 = the measured state,  x_{k+1} = F(x_k, u_k, Delta_k)  (RK4, u held),
               |u_k| <= torque_limit

with Q, R the project's weights *per control period dt* (those of the LQR, the linear MPC and
the cost metric), w_k = Delta_k / dt (so w_0 = 1, the others h / dt = 2: the sum is the
Riemann sum of the project's per-dt cost on every interval), and P the DARE solution at the
upright of the RK4 model discretised with h, with the weights of its intervals, (h/dt) Q and
(h/dt) R (times ``terminal_scale``, 1 by default).

*Why the first interval is dt*: the plan's first input is then held for exactly as long as it
is applied, the problem is the same at every control step (a time-invariant feedback law, no
phase to keep), and the previous plan is shifted by dt by interpolation
(:meth:`RtiNmpc.shift`). Near upright, with the limit inactive, the first input is u_0 = -K_0 x
with K_0 = (R + B_dt^T P B_dt)^-1 B_dt^T P A_dt (the Riccati recursion from P is stationary on
the h intervals), which is close to, but not equal to, the dt model's LQR gain: P ~= S_dt only
to the discretisation error (the tests measure both).

**One SQP step.** Linearise F at the current plan (node 0 at the measured state) in one batched
evaluation: x_{k+1} ~= A_k x_k + B_k u_k + c_k. The QP over (x, u) is then pre-stabilised with
the time-varying LQR of that linearisation (a backward Riccati recursion on the affine model,
in the augmented state [x; 1]): with v_k = u_k + K_k x_k + kappa_k, completing the square
gives, for *every* input sequence,

    sum_k w_k (x_k^T Q x_k + R u_k^2) + x_N^T P x_N = [x_0; 1]^T P~_0 [x_0; 1] + sum_k W_k v_k^2,

W_k = w_k R + B_k^T P_{k+1} B_k, so the QP is min sum W_k v_k^2 s.t. -u_max <= f + L v <= u_max,
with f the TV-LQR rollout's inputs and L unit lower-triangular: a diagonal Hessian.

**The QP** is a Drake ``MathematicalProgram`` built once (variables v (N,), one quadratic cost,
one linear constraint) whose coefficients are replaced each step with ``UpdateCoefficients``,
only after every number was checked finite. It is solved by DAQP (a dual active-set method,
exact up to rounding) from the data read back from that program, warm-started with the
shifted multipliers, and its answer is accepted only with a KKT certificate (primal
feasibility, stationarity, dual signs, complementarity, each to 1e-9 relative). A test checks
that Drake's own solver (Clarabel) on the same program gives the same answer.

**Where the time goes** (``python -m acrobot_drake.nmpc.measure``; CPU per step ~0.6 ms median
on the shared 2-core machine): the batched RK4 linearisation about half, then the condensing,
the QP (reading the program back, DAQP), the certificate, the program update. The two
recursions over the horizon (backward Riccati, forward condensing) are the only loops over
nodes; numba compiles them when installed (``_riccati_loops``, ``_forward_loops``), otherwise
their numpy forms run (~+0.4 ms).

**Robustness.** The plan's states are the previous QP's linear predictions; where one has
drifted from the model (a defect F(X_k, U_k) - X_{k+1} above ``DEFECT_LIMIT``, seen when the
limit is active over the whole horizon), the tail after it is re-simulated with the plan's inputs
before the linearisation is used (:meth:`RtiNmpc._repair`; ``info["repaired"]`` nodes). A
non-finite linearisation, recursion or plan, or a QP without certificate, never reaches Drake:
the step resets its memory to a clipped-LQR rollout, retries once from there, and says so in
``info``; if the retry fails too it applies clipped LQR.
"""

from __future__ import annotations

import dataclasses
import time

import daqp
import numpy as np
from pydrake.solvers import MathematicalProgram
from pydrake.systems.controllers import DiscreteTimeLinearQuadraticRegulator

from acrobot_drake.nmpc.model import AcrobotModel

_N_STATE = 4
#: Largest defect |F(X_k, U_k) - X_{k+1}| (max over components, rad or rad/s) a plan's node may
#: carry into the linearisation before the plan's tail is re-simulated (:meth:`RtiNmpc._repair`).
#: The dynamics' nonlinearity has the scale of ~1 rad (their sines and cosines): a linearisation
#: point farther than that from the model's own trajectory describes nothing the acrobot can do.
DEFECT_LIMIT = 1.0


@dataclasses.dataclass(frozen=True)
class RtiMemory:
    """What the RTI carries from one control step to the next (plain numpy arrays).

    Attributes:
        X: (N + 1, 4) predicted state trajectory on the next step's grid (X[0] is replaced by
            the measured state), rad and rad/s.
        U: (N,) predicted inputs, N*m.
        lam: (N,) multipliers of the QP's limit rows (> 0 at +u_max, < 0 at -u_max), the
            warm start of the QP's working set (its sign pattern).
    """

    X: np.ndarray
    U: np.ndarray
    lam: np.ndarray

    @property
    def active(self) -> np.ndarray:
        """(N,) working set as signs: +1 at +u_max, -1 at -u_max, 0 inactive."""
        return np.sign(self.lam).astype(np.int8)

    def to_vector(self) -> np.ndarray:
        """Flattened [X, U, lam] ((N + 1) * 4 + 2 N,), e.g. for a Drake discrete state."""
        return np.concatenate([self.X.ravel(), self.U, self.lam])

    @classmethod
    def from_vector(cls, vector: np.ndarray, horizon: int) -> RtiMemory:
        """Inverse of :meth:`to_vector` for horizon N."""
        vector = np.asarray(vector, dtype=float)
        n_x = (horizon + 1) * _N_STATE
        return cls(
            X=vector[:n_x].reshape(horizon + 1, _N_STATE).copy(),
            U=vector[n_x : n_x + horizon].copy(),
            lam=vector[n_x + horizon : n_x + 2 * horizon].copy(),
        )


class RtiFailure(Exception):
    """An SQP step that must not reach Drake (non-finite data, or no KKT certificate)."""


class RtiNmpc:
    """The RTI NMPC; an instance holds only constants (and the Drake program it updates).

    Use::

        nmpc = RtiNmpc(model=AcrobotModel.from_plant(), Q=Q, R=1.0, torque_limit=3.0)
        memory = None
        u, memory, info = nmpc.step(x, memory)    # every dt

    ``memory`` is an :class:`RtiMemory` (or None for a cold start: a clipped-LQR rollout).
    The Drake program ``prog`` is scratch: every coefficient is overwritten before each solve,
    so nothing carries from one step to the next except through ``memory``.
    """

    def __init__(
        self,
        *,
        model: AcrobotModel,
        Q: np.ndarray,
        R: float,
        torque_limit: float,
        dt: float = 0.01,
        h: float = 0.02,
        horizon: int = 50,
        terminal_scale: float = 1.0,
        sqp_iterations: int = 1,
    ):
        """
        Args:
            model: the analytic acrobot model (from the URDF plant).
            Q: (4, 4) symmetric PSD state weight (public order), per control period dt.
            R: input weight, 1/(N*m)^2, per control period dt.
            torque_limit: |u| bound, N*m (finite, > 0).
            dt: control period, s: the first interval. h: the other intervals, s (dt <= h).
            horizon: N >= 2 intervals.
            terminal_scale: P is this times the DARE solution (1: the DARE itself).
            sqp_iterations: Gauss-Newton SQP iterations per control step (>= 1; 1 is the RTI). A
                further iteration relinearises at the previous iteration's plan; if it fails
                (no certificate, non-finite data) the step keeps the last certified plan.
        """
        if int(sqp_iterations) < 1:
            raise ValueError(f"sqp_iterations must be >= 1, got {sqp_iterations!r}")
        if not (np.isfinite(torque_limit) and torque_limit > 0):
            raise ValueError(f"torque_limit must be finite and > 0 N*m, got {torque_limit!r}")
        if not (0 < dt <= h) or not np.isfinite(h):
            raise ValueError(f"need 0 < dt <= h, got dt={dt!r}, h={h!r}")
        if int(horizon) < 2:
            raise ValueError(f"horizon must be >= 2, got {horizon!r}")
        self.model = model
        self.N = N = int(horizon)
        self.sqp_iterations = int(sqp_iterations)
        self.dt, self.h = float(dt), float(h)
        self.limit = float(torque_limit)
        self.Q = np.array(Q, dtype=float)
        self.R = float(R)
        self.intervals = np.full(N, self.h)  # Delta_k, s
        self.intervals[0] = self.dt
        self.weights = self.intervals / self.dt  # w_k
        # Terminal cost: the DARE at the upright of the RK4 model with step h (Drake's DLQR),
        # with the h intervals' weights.
        _, G_h = model.rk4_step_and_jacobians(np.zeros(_N_STATE), 0.0, self.h)
        self.A_h, self.B_h = G_h[:, :4].copy(), G_h[:, 4:].copy()
        ratio = self.h / self.dt
        K_h, P = DiscreteTimeLinearQuadraticRegulator(self.A_h, self.B_h, ratio * self.Q, np.array([[ratio * self.R]]))
        self.K_h = np.asarray(K_h, dtype=float)[0]  # (4,), u = -K_h x
        self.P = float(terminal_scale) * np.asarray(P, dtype=float)
        # Augmented (x; 1) weights: Q~_k = blockdiag(w_k Q, 0), P~_N = blockdiag(P, 0).
        self._Qt = np.zeros((N, 5, 5))
        self._Qt[:, :4, :4] = self.weights[:, None, None] * self.Q
        self._Pt_N = np.zeros((5, 5))
        self._Pt_N[:4, :4] = self.P
        self._Rw = self.R * self.weights
        self._QR = np.zeros((N, 6, 6))  # blockdiag(Q~_k, w_k R), the Riccati recursion's stage term
        self._QR[:, :5, :5] = self._Qt
        self._QR[:, 5, 5] = self._Rw
        self._theta = self.dt / self.h  # where the next grid's nodes fall in the old intervals
        # The QP, built once: min v^T diag(W) v  s.t.  -u_max - f <= L v <= u_max - f.
        prog = MathematicalProgram()
        self.v = prog.NewContinuousVariables(N, "v")
        self.cost = prog.AddQuadraticCost(2.0 * np.eye(N), np.zeros(N), self.v, is_convex=True)
        self.limit_rows = prog.AddLinearConstraint(np.eye(N), -self.limit * np.ones(N), self.limit * np.ones(N), self.v)
        self.prog = prog
        # Compile (or load from numba's cache) the recursions now, not in the first control step.
        _riccati(np.zeros((N, 5, 6)), np.zeros((N, 6, 5)), self._QR, self._Pt_N)
        _forward(np.zeros((N, 5, 5)), np.zeros((N, 5)), np.zeros(5))

    # ------------------------------------------------------------------ memory
    def lqr_rollout(self, x: np.ndarray) -> RtiMemory:
        """The memory a cold start or a reset starts from: the RK4 model under clipped LQR (K_h) from x.

        ~2.5 ms (50 single-state RK4 steps), once per cold start or reset. A rollout on the upright
        linear model instead (~0.2 ms) was tried and dropped: it is a dynamically infeasible first
        guess away from upright, and it shrank the measured balancing radii from x1.31 to x1.24
        clipped LQR's and, once fallen, made every retry fail.
        """
        X = np.empty((self.N + 1, _N_STATE))
        U = np.empty(self.N)
        X[0] = x
        for k in range(self.N):
            U[k] = np.clip(-self.K_h @ X[k], -self.limit, self.limit)
            X[k + 1] = self.model.rk4_step(X[k], U[k], self.intervals[k])
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(U))):
            # Only a state already non-finite gets here; a zero plan keeps the memory finite.
            X, U = np.zeros_like(X), np.zeros_like(U)
        return RtiMemory(X=X, U=U, lam=np.zeros(self.N))

    def shift(self, memory: RtiMemory) -> RtiMemory:
        """Moves a plan on the grid starting at t onto the grid starting at t + dt.

        The new node 0 is the old node 1 (at t + dt); the new node k >= 1, at t_k + dt, lies a
        fraction theta = dt / h into the old interval k: linear interpolation of the states;
        the new interval k >= 1 straddles old intervals k and k + 1 in proportions
        (1 - theta, theta): the same mix of their inputs and multipliers. Beyond the horizon the
        plan is continued by clipped LQR (K_h) for one interval h, on the upright linear model (a
        warm start only: the next SQP step linearises the nonlinear model there).
        """
        X, U, lam, th = memory.X, memory.U, memory.lam, self._theta
        u_end = float(np.clip(-self.K_h @ X[-1], -self.limit, self.limit))
        X_end = self.A_h @ X[-1] + self.B_h[:, 0] * u_end
        X_next = np.empty_like(X)
        X_next[0] = X[1]
        X_next[1:-1] = (1.0 - th) * X[1:-1] + th * X[2:]
        X_next[-1] = (1.0 - th) * X[-1] + th * X_end
        U_ext = np.append(U, u_end)
        lam_ext = np.append(lam, 0.0)
        U_next = np.empty_like(U)
        lam_next = np.empty_like(lam)
        U_next[0], lam_next[0] = U[1], lam[1]
        U_next[1:] = (1.0 - th) * U_ext[1:-1] + th * U_ext[2:]
        lam_next[1:] = (1.0 - th) * lam_ext[1:-1] + th * lam_ext[2:]
        return RtiMemory(X=X_next, U=U_next, lam=lam_next)

    # ------------------------------------------------------------------ the step
    def step(self, x: np.ndarray, memory: RtiMemory | None):
        """One control step: an SQP iteration from the shifted plan, then the shift.

        Args:
            x: (4,) measured public state (rad, rad/s).
            memory: the previous step's ``new_memory``, or None (cold start).

        Returns:
            (u, new_memory, info): u in N*m (|u| <= torque_limit always), the shifted plan for
            the next step, and a dict: ``qp_iterations``, ``reset`` (bool), ``reset_reason``,
            ``cold_start``, ``fallback`` (clipped LQR applied), ``sqp_iterations`` (certified SQP
            iterations taken; ``qp_iterations`` sums theirs), ``n_active``, ``kkt`` residuals,
            ``repaired`` (plan nodes re-simulated before the first iteration's linearisation),
            ``times`` (s, wall, per phase) and ``cpu_time`` (s, process time of the step).
        """
        cpu0, wall0 = time.process_time(), time.perf_counter()
        x = np.asarray(x, dtype=float)
        info = {"cold_start": memory is None, "reset": False, "reset_reason": "", "fallback": False, "repaired": 0}
        if not np.all(np.isfinite(x)):
            info.update(reset=True, reset_reason="non-finite state", fallback=True, qp_iterations=0)
            memory = RtiMemory(X=np.zeros((self.N + 1, 4)), U=np.zeros(self.N), lam=np.zeros(self.N))
            info["cpu_time"] = time.process_time() - cpu0
            return 0.0, memory, info
        if memory is None:
            memory = self.lqr_rollout(x)
        try:
            plan, qp = self.iterate(x, memory)
        except RtiFailure as failure:
            info.update(reset=True, reset_reason=str(failure))
            memory = self.lqr_rollout(x)
            try:
                plan, qp = self.iterate(x, memory)
            except RtiFailure as second:
                info["reset_reason"] += f"; retry: {second}"
                info.update(fallback=True, qp_iterations=0)
                plan, qp = memory, {}
        info.update(qp)
        info["sqp_iterations"] = 0 if info["fallback"] else 1
        if not info["fallback"]:
            for _ in range(self.sqp_iterations - 1):
                try:
                    plan, qp = self.iterate(x, plan)
                except RtiFailure as failure:
                    # Keep the last certified plan; the step is still one of the RTI.
                    info["extra_iteration_failure"] = str(failure)
                    break
                info["sqp_iterations"] += 1
                info["qp_iterations"] += qp["qp_iterations"]
                info.update(n_active=qp["n_active"], kkt=qp["kkt"], polished=info["polished"] or qp["polished"])
                for name, value in qp["times"].items():
                    info["times"][name] += value
        u = float(np.clip(plan.U[0], -self.limit, self.limit))
        if info["fallback"]:
            u = float(np.clip(-self.K_h @ x, -self.limit, self.limit))
        t_shift = time.perf_counter()
        new_memory = self.shift(plan)
        info.setdefault("times", {})["shift"] = time.perf_counter() - t_shift
        info["times"]["total"] = time.perf_counter() - wall0
        info["cpu_time"] = time.process_time() - cpu0
        return u, new_memory, info

    def iterate(self, x: np.ndarray, memory: RtiMemory) -> tuple[RtiMemory, dict]:
        """One Gauss-Newton SQP iteration from ``memory``'s plan (node 0 set to x), no shift.

        Returns:
            (plan, info): the QP's full step as a plan on the same grid, and its diagnostics.

        Raises:
            RtiFailure: non-finite data anywhere, or a QP answer without a KKT certificate.
        """
        N, times = self.N, {}
        t = time.perf_counter()
        X = memory.X.copy()
        X[0] = x
        U = memory.U
        # --- linearise: one batched RK4 + Jacobians over the N intervals.
        F, G = self.model.rk4_step_and_jacobians(X[:-1], U, self.intervals)
        X, F, G, repaired = self._repair(X, U, F, G)
        if not (np.all(np.isfinite(F)) and np.all(np.isfinite(G))):
            raise RtiFailure("non-finite linearisation")
        # Augmented affine model [x; 1]: At_k = [[A_k, c_k], [0, 1]], bt_k = [B_k; 0].
        ABt = np.zeros((N, 5, 6))
        ABt[:, :4, :4] = G[:, :, :4]
        ABt[:, :4, 4] = F - np.einsum("kij,kj->ki", G[:, :, :4], X[:-1]) - G[:, :, 4] * U[:, None]
        ABt[:, 4, 4] = 1.0
        ABt[:, :4, 5] = G[:, :, 4]
        ABtT = np.ascontiguousarray(np.swapaxes(ABt, 1, 2))
        times["linearise"] = time.perf_counter() - t
        # --- backward Riccati recursion on the affine model (TV-LQR of the linearisation).
        t = time.perf_counter()
        Gs = _riccati(ABt, ABtT, self._QR, self._Pt_N)
        W = Gs[:, 5, 5].copy()
        if not (np.all(np.isfinite(Gs)) and np.all(W > 0.0)):
            raise RtiFailure("non-finite or non-positive Riccati recursion")
        Kt = Gs[:, 5, :5] / W[:, None]  # u_k = -Kt_k [x_k; 1] + v_k
        times["riccati"] = time.perf_counter() - t
        # --- forward: x_k = Z_k [v; 1] with Z_0 = [0 .. 0, x_0], Z_{k+1} = Acl_k Z_k + bt_k e_k^T.
        t = time.perf_counter()
        Acl = ABt[:, :, :5] - ABt[:, :, 5:6] * Kt[:, None, :]  # (N, 5, 5)
        Z = _forward(Acl, np.ascontiguousarray(ABt[:, :, 5]), np.append(x, 1.0))
        # u_k = -Kt_k Z_k [v; 1] + v_k: L = -Kt Z (first N columns) + I, f = the last column.
        Lf = -np.matmul(Kt[:, None, :], Z[:N])[:, 0, :]
        L = Lf[:, :N]
        L[np.diag_indices(N)] += 1.0
        f = Lf[:, N].copy()
        if not (np.all(np.isfinite(L)) and np.all(np.isfinite(f))):
            raise RtiFailure("non-finite condensed QP")
        times["condense"] = time.perf_counter() - t
        # --- update the Drake program (finite data only), read it back, solve, certify.
        t = time.perf_counter()
        self.cost.evaluator().UpdateCoefficients(2.0 * np.diag(W), np.zeros(N), 0.0, is_convex=True)
        self.limit_rows.evaluator().UpdateCoefficients(L, -self.limit - f, self.limit - f)
        times["update"] = time.perf_counter() - t
        t = time.perf_counter()
        v, lam, iterations = self._solve_program(memory.lam)
        times["qp"] = time.perf_counter() - t
        t = time.perf_counter()
        u_plan = f + L @ v
        polished = False
        try:
            kkt = self._certificate(W, L, u_plan, v, lam)
        except RtiFailure:
            # DAQP stops at its own tolerances (seen: 1e-7 N*m over the limit, far from upright):
            # solve the equality-constrained QP of its active set exactly and certify that.
            v, lam = self._polish(W, L, f, lam)
            u_plan = f + L @ v
            kkt = self._certificate(W, L, u_plan, v, lam)
            polished = True
        times["certify"] = time.perf_counter() - t
        vt = np.append(v, 1.0)
        X_plan = Z[:, :4, :] @ vt
        if not (np.all(np.isfinite(X_plan)) and np.all(np.isfinite(u_plan))):
            raise RtiFailure("non-finite plan")
        plan = RtiMemory(X=X_plan, U=u_plan, lam=lam)
        info = {
            "qp_iterations": iterations,
            "n_active": int(np.count_nonzero(lam)),
            "kkt": kkt,
            "polished": polished,
            "repaired": repaired,
            "times": times,
        }
        return plan, info

    def _repair(self, X, U, F, G):
        """Re-simulates the plan's tail from its first node whose defect exceeds ``DEFECT_LIMIT``.

        The plan's states are the previous QP's *linear* predictions. Far from upright (the
        limit active over the whole horizon) those drift from the nonlinear model, the next
        linearisation is taken at states the acrobot cannot reach, its Jacobians grow with the
        velocities, and the following prediction drifts further: measured on a falling run
        (docs/nmpc.md), the defects grew step by step to 3e19 and the Riccati recursion of the
        next linearisation overflowed. The defects d_k = F(X_k, U_k) - X_{k+1} come free with the
        linearisation; where one exceeds the limit, the nodes after it are replaced by the RK4
        rollout of the plan's own inputs (a dynamically consistent plan, no defects), and the
        tail is relinearised there. Near upright the defects are ~1e-4 and this costs nothing.

        Returns:
            (X, F, G, repaired): the (possibly) repaired plan states and linearisation, and the
            number of nodes re-simulated (0 on the fast path).
        """
        defect = np.max(np.abs(F - X[1:]), axis=1)
        bad = np.flatnonzero(~(defect <= DEFECT_LIMIT))
        if bad.size == 0:
            return X, F, G, 0
        j = int(bad[0])
        if not (np.all(np.isfinite(X)) and np.all(np.isfinite(F[j]))):
            # A corrupt memory (non-finite, or overflowing at the drift's start) is not drift:
            # the checks after this raise, and the step resets.
            return X, F, G, 0
        X = X.copy()
        X[j + 1] = F[j]
        for k in range(j + 1, self.N):
            X[k + 1] = self.model.rk4_step(X[k], U[k], self.intervals[k])
        if j + 1 < self.N:
            F, G = F.copy(), G.copy()
            tail = slice(j + 1, self.N)
            F[tail], G[tail] = self.model.rk4_step_and_jacobians(X[tail], U[tail], self.intervals[tail])
        return X, F, G, self.N - j

    def _solve_program(self, lam_start: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
        """DAQP on the data of ``self.prog`` (as updated), warm-started from ``lam_start``."""
        cost, rows = self.cost.evaluator(), self.limit_rows.evaluator()
        H = cost.Q()
        A = rows.GetDenseA()
        lb, ub = rows.lower_bound(), rows.upper_bound()
        start = np.where(np.isfinite(lam_start), lam_start, 0.0)
        v, _, exitflag, qp_info = daqp.solve(H, cost.b(), A, ub, lb, dual_start=start)
        if exitflag != 1:
            raise RtiFailure(f"DAQP exit flag {exitflag}")
        lam = np.asarray(qp_info["lam"], dtype=float)
        return np.asarray(v, dtype=float), lam, int(qp_info["iterations"])

    def _polish(self, W, L, f, lam):
        """min sum W v^2 s.t. (f + L v)_i = sign(lam_i) u_max on DAQP's active set, exactly.

        With H = 2 diag(W): v = -H^-1 L_A^T mu, (L_A H^-1 L_A^T) mu = -(b_A), b_A = s_A u_max - f_A.
        """
        active = np.flatnonzero(lam)
        lam_new = np.zeros_like(lam)
        if active.size == 0:
            return np.zeros_like(f), lam_new
        LA = L[active]
        Hinv = 0.5 / W
        b = np.sign(lam[active]) * self.limit - f[active]
        with np.errstate(all="ignore"):
            mu = np.linalg.solve((LA * Hinv) @ LA.T, -b)
        lam_new[active] = mu
        return -Hinv * (LA.T @ mu), lam_new

    def _certificate(self, W, L, u_plan, v, lam) -> dict:
        """The QP's KKT conditions at (v, lam); raises RtiFailure unless all hold to 1e-9 relative.

        For min v^T diag(W) v s.t. -u_max <= u = f + L v <= u_max with multipliers lam (> 0 on
        an upper bound, < 0 on a lower): stationarity 2 W v + L^T lam = 0, primal |u| <= u_max,
        complementarity lam_k != 0 only where u_k = sign(lam_k) u_max.
        """
        scale = max(1.0, self.limit)
        primal = float(np.max(np.abs(u_plan)) - self.limit)
        stationarity = float(np.max(np.abs(2.0 * W * v + L.T @ lam)))
        stat_scale = max(1.0, float(np.max(np.abs(2.0 * W * v))), float(np.max(np.abs(L.T @ lam))))
        active = lam != 0.0
        complementarity = float(np.max(np.abs(u_plan[active] - np.sign(lam[active]) * self.limit), initial=0.0))
        kkt = {"primal": primal, "stationarity": stationarity / stat_scale, "complementarity": complementarity}
        if not (
            np.isfinite(primal)
            and np.isfinite(stationarity)
            and primal <= 1e-9 * scale
            and stationarity <= 1e-9 * stat_scale
            and complementarity <= 1e-9 * scale
        ):
            raise RtiFailure(f"QP answer without KKT certificate {kkt}")
        return kkt


def _riccati_py(ABt: np.ndarray, ABtT: np.ndarray, QR: np.ndarray, Pt_N: np.ndarray) -> np.ndarray:
    """The backward Riccati recursion of the affine model in the augmented state [x; 1].

    Gs_k = [At_k bt_k]^T Pt_{k+1} [At_k bt_k] + blockdiag(Q~_k, w_k R) (6 x 6), from which
    W_k = Gs_k[5, 5], Kt_k = Gs_k[5, :5] / W_k and Pt_k = Gs_k[:5, :5] - W_k Kt_k^T Kt_k.

    Args:
        ABt: (N, 5, 6) [At_k | bt_k]. ABtT: (N, 6, 5) its transposes, contiguous.
        QR: (N, 6, 6) stage weights. Pt_N: (5, 5) terminal weight.

    Returns:
        Gs (N, 6, 6).
    """
    N = ABt.shape[0]
    Gs = np.empty((N, 6, 6))
    Pt = Pt_N.copy()
    for k in range(N - 1, -1, -1):
        Gk = ABtT[k] @ (Pt @ ABt[k]) + QR[k]
        Gs[k] = Gk
        g = Gk[:5, 5].copy()
        Pt = Gk[:5, :5] - np.outer(g, g) / Gk[5, 5]
    return Gs


def _forward_py(Acl: np.ndarray, Bt: np.ndarray, x0t: np.ndarray) -> np.ndarray:
    """Z_0 = [0 .. 0, x0t], Z_{k+1} = Acl_k Z_k + Bt_k e_k^T: augmented states as maps of [v; 1].

    Args:
        Acl: (N, 5, 5) closed-loop augmented matrices. Bt: (N, 5) augmented input columns.
        x0t: (5,) [x_0; 1].

    Returns:
        Z (N + 1, 5, N + 1): [x_k; 1] = Z_k [v; 1].
    """
    N = Acl.shape[0]
    Z = np.zeros((N + 1, 5, N + 1))
    Z[0, :, N] = x0t
    for k in range(N):
        Z[k + 1] = Acl[k] @ Z[k]
        Z[k + 1, :, k] = Bt[k]
    return Z


def _riccati_loops(ABt: np.ndarray, ABtT: np.ndarray, QR: np.ndarray, Pt_N: np.ndarray) -> np.ndarray:
    """:func:`_riccati_py` written as scalar loops, for numba (unused ``ABtT`` kept for one signature)."""
    N = ABt.shape[0]
    Gs = np.empty((N, 6, 6))
    Pt = Pt_N.copy()
    tmp = np.empty((5, 6))
    for k in range(N - 1, -1, -1):
        A = ABt[k]
        for i in range(5):
            for j in range(6):
                acc = 0.0
                for m in range(5):
                    acc += Pt[i, m] * A[m, j]
                tmp[i, j] = acc
        for i in range(6):
            for j in range(6):
                acc = QR[k, i, j]
                for m in range(5):
                    acc += A[m, i] * tmp[m, j]
                Gs[k, i, j] = acc
        w = Gs[k, 5, 5]
        for i in range(5):
            for j in range(5):
                Pt[i, j] = Gs[k, i, j] - Gs[k, i, 5] * Gs[k, j, 5] / w
    return Gs


def _forward_loops(Acl: np.ndarray, Bt: np.ndarray, x0t: np.ndarray) -> np.ndarray:
    """:func:`_forward_py` written as scalar loops, for numba."""
    N = Acl.shape[0]
    Z = np.zeros((N + 1, 5, N + 1))
    for i in range(5):
        Z[0, i, N] = x0t[i]
    for k in range(N):
        for i in range(5):
            for j in range(N + 1):
                acc = 0.0
                for m in range(5):
                    acc += Acl[k, i, m] * Z[k, m, j]
                Z[k + 1, i, j] = acc
            Z[k + 1, i, k] = Bt[k, i]
    return Z


# The two recursions are the only loops over nodes. With numba (a dependency; importable or not)
# their scalar-loop forms are compiled (~3 s once, then loaded from numba's on-disk cache):
# ~0.01 + 0.02 ms per step instead of ~0.3 ms for the numpy forms, which are the fallback. A
# test checks both give the same numbers.
try:
    import numba

    _riccati = numba.njit(cache=True)(_riccati_loops)
    _forward = numba.njit(cache=True)(_forward_loops)
    COMPILED = True
except ImportError:  # pragma: no cover - numba absent
    _riccati, _forward = _riccati_py, _forward_py
    COMPILED = False


class ConvergedReference:
    """The RTI's NLP solved to convergence by SNOPT or IPOPT through a MathematicalProgram.

    Decision variables X (N + 1, 4) and U (N,) on the RTI's grid; x_0 fixed to the measured state
    by a bounding box; one RK4 defect constraint per interval (values and exact gradients from
    :meth:`AcrobotModel.rk4_step_and_jacobians`, fed to Drake's AutoDiff); the same quadratic
    cost and terminal P; |u| <= torque_limit as bounds. Always capped in iterations and time.
    """

    def __init__(self, nmpc: RtiNmpc, *, solver: str = "snopt", max_iterations: int = 500, time_limit: float = 60.0):
        """
        Args:
            nmpc: the RTI whose NLP to solve (grid, weights, P, limit, model).
            solver: "snopt" or "ipopt".
            max_iterations: major (SNOPT) or outer (IPOPT) iteration cap.
            time_limit: wall-time cap, s (SNOPT's "Time limit", IPOPT's "max_cpu_time").
        """
        from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

        self.nmpc = nmpc
        N, model = nmpc.N, nmpc.model
        prog = MathematicalProgram()
        self.X = prog.NewContinuousVariables(N + 1, 4, "x")
        self.U = prog.NewContinuousVariables(N, "u")
        self.initial = prog.AddBoundingBoxConstraint(np.zeros(4), np.zeros(4), self.X[0])
        for k in range(N):
            prog.AddConstraint(
                _DefectEvaluator(model, float(nmpc.intervals[k])),
                np.zeros(4),
                np.zeros(4),
                np.concatenate([self.X[k], [self.U[k]], self.X[k + 1]]),
            )
            prog.AddQuadraticCost(2.0 * nmpc.weights[k] * nmpc.Q, np.zeros(4), self.X[k], is_convex=True)
        prog.AddQuadraticCost(2.0 * nmpc.P, np.zeros(4), self.X[N], is_convex=True)
        prog.AddQuadraticCost(2.0 * np.diag(nmpc._Rw), np.zeros(N), self.U, is_convex=True)
        prog.AddBoundingBoxConstraint(-nmpc.limit, nmpc.limit, self.U)
        self.prog = prog
        self.options = SolverOptions()
        if solver == "snopt":
            self.solver = SnoptSolver()
            sid = self.solver.solver_id()
            self.options.SetOption(sid, "Major iterations limit", int(max_iterations))
            self.options.SetOption(sid, "Iterations limit", 100 * int(max_iterations))
            self.options.SetOption(sid, "Major optimality tolerance", 1e-10)
            self.options.SetOption(sid, "Major feasibility tolerance", 1e-10)
            self.options.SetOption(sid, "Time limit", float(time_limit))
        elif solver == "ipopt":
            self.solver = IpoptSolver()
            sid = self.solver.solver_id()
            self.options.SetOption(sid, "max_iter", int(max_iterations))
            self.options.SetOption(sid, "max_cpu_time", float(time_limit))
            self.options.SetOption(sid, "tol", 1e-12)
        else:
            raise ValueError(f"solver must be 'snopt' or 'ipopt', got {solver!r}")

    def solve(self, x0: np.ndarray, guess: RtiMemory | None = None):
        """Solves from the public state x0 (4,), starting from ``guess`` (default: clipped-LQR rollout).

        Returns:
            (plan, result): an :class:`RtiMemory` (lam zero) and Drake's MathematicalProgramResult.
        """
        x0 = np.asarray(x0, dtype=float)
        guess = guess or self.nmpc.lqr_rollout(x0)
        self.initial.evaluator().set_bounds(x0, x0)
        initial = np.zeros(self.prog.num_vars())
        self.prog.SetDecisionVariableValueInVector(self.X, guess.X, initial)
        self.prog.SetDecisionVariableValueInVector(self.U, guess.U, initial)
        result = self.solver.Solve(self.prog, initial, self.options)
        plan = RtiMemory(X=result.GetSolution(self.X), U=result.GetSolution(self.U), lam=np.zeros(self.nmpc.N))
        return plan, result

    def cost(self, plan: RtiMemory) -> float:
        """The NLP's cost of a plan."""
        nmpc = self.nmpc
        stage = np.einsum("ki,ij,kj->k", plan.X[:-1], nmpc.Q, plan.X[:-1]) + nmpc.R * plan.U**2
        return float(nmpc.weights @ stage + plan.X[-1] @ nmpc.P @ plan.X[-1])


class _DefectEvaluator:
    """z = [x_k (4), u_k, x_{k+1} (4)] -> F(x_k, u_k, Delta) - x_{k+1}, for doubles or AutoDiffXd."""

    def __init__(self, model: AcrobotModel, interval: float):
        self.model, self.interval = model, interval

    def __call__(self, z):
        from pydrake.autodiffutils import ExtractGradient, ExtractValue, InitializeAutoDiff

        if z.dtype != object:
            return self.model.rk4_step(z[:4], z[4], self.interval) - z[5:]
        value = ExtractValue(z)[:, 0]
        F, G = self.model.rk4_step_and_jacobians(value[:4], value[4], self.interval)
        jacobian = np.hstack([G, -np.eye(4)])  # d defect / d z, 4 x 9
        return InitializeAutoDiff(F - value[5:], jacobian @ ExtractGradient(z))[:, 0]
