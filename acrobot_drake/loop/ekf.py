"""An extended Kalman filter on the nonlinear acrobot: the estimator for states far from upright.

The steady-state filter (:mod:`acrobot_drake.loop.estimator`) is designed on the upright linear
model; hanging down that model has gravity the wrong way round, and a swinging acrobot leaves it
altogether. This filter predicts with the nonlinear model instead (public order, x in rad and
rad/s, u in N*m, y the two joint angles in rad)::

    x_{k+1} = F(x_k, u_k) + w_k,   w_k ~ N(0, W)     F: ``substeps`` RK4 steps over dt, u held
    y_k     = C x_k + v_k,         v_k ~ N(0, V)     C = [[1,0,0,0],[0,0,1,0]]

F is :class:`acrobot_drake.nmpc.model.AcrobotModel`'s RK4 step (the analytic model read from
the URDF plant, tested equal to the MultibodyPlant's dynamics and its Jacobians to Drake's
AutoDiff plant: not another model), and G = dF/dx its exact Jacobian through the RK4 stages.
One period::

    predict:  x⁻ = F(x̂, u),  P⁻ = G P G^T + W                          (G at x̂, u)
    correct:  S = C P⁻ C^T + V,  L = P⁻ C^T S^-1,
              x̂ = x⁻ + L wrap(y - C x⁻),  P = (I - L C) P⁻ (I - L C)^T + L V L^T  (Joseph form)

**Mass uncertainty** (``mass_scale_std`` = (s1, s2), default 0). The filter predicts with the
URDF's masses; the plant may differ (``model_error``). With s_i > 0 each prediction adds to W
what such an error would move the prediction by over the period::

    P⁻ = G P G^T + W + G_theta diag(s1^2, s2^2) G_theta^T,   G_theta = dF/dtheta at theta = 0,

theta_i the relative error of link i's mass and central inertia (scaled together, as
``model_error.mass_scale`` scales the plant's). G_theta is a central difference of F in theta_i
(step 1e-4: truncation ~1e-8 relative, far below the term). It is large while the acrobot swings
(gravity and inertia torques of several N*m) and vanishes only at the upright at rest with no
torque. Balancing, the torque and the state are small but not zero, and a mass error changes the
response to them, so with s_i > 0 the filter does not become the steady-state one at the upright
(its gain stays larger: measured in docs/swingup.md); with s = 0 it does. This treats a constant
parameter error as white noise, so it widens the covariance where the model is least trustworthy
rather than estimating the masses (an augmented state would): a heuristic, measured in
docs/swingup.md.

**Estimating the masses** (``estimate_masses``, off by default). Instead of widening W, the
filter can carry theta = (theta_1, theta_2) as two more states, a random walk of std
``mass_walk_std`` per period, with the prior theta = 0 and std ``mass_scale_std``::

    [x; theta]_{k+1} = [F_theta(x_k, u_k); theta_k],   A = [[G, G_theta], [0, I]],
    P⁻ = A P A^T + blockdiag(W, mass_walk_std^2 I),     y_k = [C, 0] [x; theta] + v_k,

F_theta the RK4 step of the model with link i's mass and central inertia times (1 + theta_i),
G its Jacobian in x (exact) and G_theta its derivative in theta (central differences, step 1e-4).
The estimate the loop sees is the x part; theta is the filter's own (clipped to +-0.5). Moving,
the readings tell the masses apart (measured in docs/swingup.md); at rest at the upright they do
not, and theta keeps its last value.

V is the encoders' error variance as the scenario states it (``measurement_noise_std``; the
honest value is noise_std^2 + delta^2 / 12, delta one count: the rounding error is uniform on
one count). The torque u is the one the plant received on [t_{k-1}, t_k) (after saturation and
delay), as for the steady-state filter.

Timing is the steady-state filter's (its module docstring): with fresh readings the output at
t_k is x̂_{k|k} (predict with u_{k-1}, correct with y_k); with one-sample-late readings it is
x̂_{k|k-1} (correct with y_{k-1}, predict with u_{k-1}). At t_0 there is no prediction: the
initial estimate and covariance are the prior of t_0 (corrected by y_0 with fresh readings,
output as they are with late ones).

**Angles.** The model is 2 pi-periodic in q1 and q2, so the filter works on wrapped angles, as
the rest of the loop does: innovations are wrapped to [-pi, pi] (a reading of -pi + 1 mrad and
a prediction of pi - 1 mrad differ by 2 mrad, not 2 pi), and the estimate's angles are wrapped
to [-pi, pi] after every step, so its memory, its output, the swing-up law (energy and PD term
on wrapped angles) and the balancing controllers (upright at 0) all see one convention. The
covariance is unaffected by wrapping (a shift by 2 pi has Jacobian I).

**Hand-off.** One filter runs the whole run: there is no switch. The balancing controller, after
the swing-up hands off, reads the same estimate the swing-up law read. Near the upright, with
x̂ and u near 0, G tends to the upright zero-order-hold Ad (to RK4's truncation, ~1e-8
relative here) and, without mass uncertainty, P to the steady-state filter's Riccati solution,
so the EKF becomes the steady-state filter there (a test checks the gain). A switch would need a rule and a handed-over
covariance, and buys nothing the converged filter does not already do.

**State in the Context.** The estimate (4) and the covariance (16, row-major) are two discrete
state vectors of :class:`ExtendedKalmanFilterSystem`, both updated at every t_k: a fresh Context
starts the same run, bit for bit.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from acrobot_drake.loop.estimator import C_ANGLES, check_noise_model
from acrobot_drake.nmpc.model import AcrobotModel
from acrobot_drake.state import wrap_angle, wrap_angles


@dataclasses.dataclass(frozen=True)
class ExtendedKalmanFilter:
    """The EKF's constants: model, period, noise model, timing. Holds no per-step state.

    Attributes:
        model: the acrobot (from the URDF plant).
        dt: sample period, s. substeps: RK4 steps per period in the prediction (>= 1).
        W: (4, 4) process noise covariance per period, public order (rad^2, rad^2/s^2).
        V: (2, 2) measurement noise covariance, rad^2.
        delay_steps: 0 (output x̂_{k|k}) or 1 (output x̂_{k|k-1}, readings one period old).
        mass_scale_std: (2,) the links' relative mass uncertainty (0: none; module docstring).
        estimate_masses: carry the mass scales as states (module docstring) instead of widening W.
        mass_walk_std: with ``estimate_masses``, the per-period std of their random walk (dimensionless).
    """

    model: AcrobotModel
    dt: float
    substeps: int
    W: np.ndarray
    V: np.ndarray
    delay_steps: int
    mass_scale_std: tuple[float, float] = (0.0, 0.0)
    estimate_masses: bool = False
    mass_walk_std: float = 0.0

    #: |theta_i| <= this: the estimated mass scales stay within +-50% of the URDF's.
    MASS_SCALE_BOUND = 0.5

    @property
    def size(self) -> int:
        """The filter's state size: 4, or 6 with the mass scales."""
        return 6 if self.estimate_masses else 4

    def initial_state(self, initial_estimate) -> np.ndarray:
        """(size,) the filter's state before the first reading: the estimate (4,), and theta = 0."""
        x = np.asarray(initial_estimate, dtype=float)
        return np.concatenate([x, np.zeros(2)]) if self.estimate_masses else x.copy()

    def initial_covariance(self, initial_std) -> np.ndarray:
        """(size, size) its covariance: diag(initial_std^2), and diag(mass_scale_std^2) for theta."""
        P = initial_covariance(initial_std)
        if not self.estimate_masses:
            return P
        out = np.zeros((6, 6))
        out[:4, :4] = P
        out[4:, 4:] = np.diag(np.square(self.mass_scale_std))
        return out

    @classmethod
    def make(
        cls,
        *,
        dt: float,
        process_noise_std: np.ndarray,
        measurement_noise_std: np.ndarray,
        delay_steps: int,
        substeps: int = 1,
        model: AcrobotModel | None = None,
        mass_scale_std=(0.0, 0.0),
        estimate_masses: bool = False,
        mass_walk_std: float = 0.0,
    ) -> "ExtendedKalmanFilter":
        """The filter for a period dt (s), per-period process noise std (4,) (rad, rad/s), encoder
        noise std (2,) (rad, > 0), readings 0 or 1 period late, the links' relative mass uncertainty
        (2,) (dimensionless, >= 0); the model defaults to the URDF's.

        Raises:
            ValueError: a bad size or value.
        """
        w, v = check_noise_model(process_noise_std, measurement_noise_std, delay_steps)
        if isinstance(substeps, bool) or not isinstance(substeps, int) or substeps < 1:
            raise ValueError(f"substeps must be an integer >= 1, got {substeps!r}")
        if not (np.isfinite(dt) and dt > 0):
            raise ValueError(f"dt must be a finite period > 0 in s, got {dt!r}")
        s = np.asarray(mass_scale_std, dtype=float)
        if s.shape != (2,) or not np.all(np.isfinite(s)) or np.any(s < 0):
            raise ValueError(f"mass_scale_std must be 2 finite numbers >= 0, got {mass_scale_std!r}")
        if estimate_masses and not np.all(s > 0):
            raise ValueError(f"estimate_masses needs mass_scale_std > 0 (the prior std), got {mass_scale_std!r}")
        if not (np.isfinite(mass_walk_std) and mass_walk_std >= 0):
            raise ValueError(f"mass_walk_std must be a finite number >= 0, got {mass_walk_std!r}")
        return cls(
            model=model or AcrobotModel.from_plant(),
            dt=float(dt),
            substeps=int(substeps),
            W=np.diag(w**2),
            V=np.diag(v**2),
            delay_steps=int(delay_steps),
            mass_scale_std=(float(s[0]), float(s[1])),
            estimate_masses=bool(estimate_masses),
            mass_walk_std=float(mass_walk_std),
        )

    def scaled_model(self, theta) -> AcrobotModel:
        """The model with link i's mass and central inertia times (1 + theta_i)."""
        m, (a, b) = self.model, (float(theta[0]), float(theta[1]))
        return dataclasses.replace(m, m1=m.m1 * (1 + a), J1=m.J1 * (1 + a), m2=m.m2 * (1 + b), J2=m.J2 * (1 + b))

    def propagate(self, x: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
        """F(x, u) (4,) and G = dF/dx (4, 4): ``substeps`` RK4 steps of dt / substeps, u (N*m) held.
        With ``estimate_masses`` x is (6,) [state, theta]: (F_theta(x, u), theta) and A (6, 6)."""
        h = self.dt / self.substeps
        if self.estimate_masses:
            theta = np.asarray(x[4:], dtype=float)
            model, z = self.scaled_model(theta), np.asarray(x[:4], dtype=float)
        else:
            model, z = self.model, x
        G = np.eye(4)
        for _ in range(self.substeps):
            z, J = model.rk4_step_and_jacobians(z, u, h)
            G = J[:, :4] @ G
        if not self.estimate_masses:
            return z, G
        A = np.eye(6)
        A[:4, :4] = G
        A[:4, 4:] = self.mass_sensitivity(x[:4], u, theta=theta)
        return np.concatenate([z, theta]), A

    def mass_sensitivity(self, x: np.ndarray, u: float, *, theta=(0.0, 0.0)) -> np.ndarray:
        """(4, 2) G_theta = dF/dtheta at (x, u) and the mass scales theta (default: the URDF's): F's change per
        relative error of link 1's and link 2's mass and central inertia (scaled together), by central
        differences with step 1e-4."""
        step, h, columns = 1e-4, self.dt / self.substeps, []
        for i in range(2):
            ends = []
            for sign in (1.0, -1.0):
                shifted = np.array(theta, dtype=float)
                shifted[i] += sign * step
                model = self.scaled_model(shifted)
                z = np.asarray(x, dtype=float)
                for _ in range(self.substeps):
                    z = model.rk4_step(z, u, h)
                ends.append(z)
            columns.append((ends[0] - ends[1]) / (2.0 * step))
        return np.column_stack(columns)

    def process_noise(self, x: np.ndarray, u: float) -> np.ndarray:
        """The covariance a prediction from (x, u) adds: W (4, 4), plus the mass uncertainty's term if set;
        with ``estimate_masses`` blockdiag(W, mass_walk_std^2 I) (6, 6)."""
        if self.estimate_masses:
            Q = np.zeros((6, 6))
            Q[:4, :4] = self.W
            Q[4:, 4:] = self.mass_walk_std**2 * np.eye(2)
            return Q
        if not any(self.mass_scale_std):
            return self.W
        G_theta = self.mass_sensitivity(x, u)
        return self.W + (G_theta * np.square(self.mass_scale_std)) @ G_theta.T

    def predict(self, x: np.ndarray, P: np.ndarray, u: float) -> tuple[np.ndarray, np.ndarray]:
        """The prior (x⁻ (4,), P⁻ (4, 4)) one period after (x, P) under torque u (N*m)."""
        x_next, G = self.propagate(x, u)
        P_next = G @ P @ G.T + self.process_noise(x, u)
        return x_next, 0.5 * (P_next + P_next.T)

    @property
    def C(self) -> np.ndarray:
        """(2, size) the measurement matrix of the filter's state: the angles."""
        return C_ANGLES if not self.estimate_masses else np.hstack([C_ANGLES, np.zeros((2, 2))])

    def gain(self, P_prior: np.ndarray) -> np.ndarray:
        """(size, 2) L = P⁻ C^T (C P⁻ C^T + V)^-1, the measurement-update gain for a prior covariance."""
        C = self.C
        S = C @ P_prior @ C.T + self.V
        return np.linalg.solve(S, C @ P_prior).T  # S and P⁻ are symmetric

    def correct(self, x: np.ndarray, P: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The posterior (x̂ (size,), P (size, size)) of a prior (x, P) and a reading y (2,), rad."""
        L, C = self.gain(P), self.C
        x_post = x + L @ wrap_angle(np.asarray(y, dtype=float) - C @ x)
        if self.estimate_masses:
            x_post[4:] = np.clip(x_post[4:], -self.MASS_SCALE_BOUND, self.MASS_SCALE_BOUND)
        I_LC = np.eye(self.size) - L @ C
        P_post = I_LC @ P @ I_LC.T + L @ self.V @ L.T
        return x_post, 0.5 * (P_post + P_post.T)

    def step(
        self, x: np.ndarray, P: np.ndarray, y: np.ndarray, u_previous: float, *, first: bool = False
    ) -> tuple[np.ndarray, np.ndarray]:
        """One filter step at t_k, as the Drake system runs it.

        Args:
            x, P: the memory: (4,) estimate and (4, 4) covariance of x̂_{k-1|k-1} (delay 0) or
                x̂_{k-1|k-2} (delay 1); at t_0 the initial estimate and covariance.
            y: (2,) the reading available at t_k (of t_k for delay 0, of t_{k-1} for delay 1), rad.
            u_previous: torque applied on [t_{k-1}, t_k), N*m (unused at t_0).
            first: True at t_0: no prediction (the memory is the prior of t_0); with delay 1
                no reading exists yet either, so the memory is returned as it is.

        Returns:
            The estimate used at t_k (4,), angles wrapped, and its covariance (4, 4): x̂_{k|k}
            or x̂_{k|k-1}; they are also the next step's memory.
        """
        x = np.asarray(x, dtype=float)
        P = np.asarray(P, dtype=float)
        if self.delay_steps == 0:
            if not first:
                x, P = self.predict(x, P, u_previous)
            x, P = self.correct(x, P, y)
        elif not first:
            x, P = self.correct(x, P, y)
            x, P = self.predict(x, P, u_previous)
        return wrap_angles(x), P

    @classmethod
    def for_scenario(cls, scenario) -> "ExtendedKalmanFilter":
        """The filter a scenario's loop runs: its dt, its ``estimator`` noise model and substeps, its sensors' delay."""
        cfg = scenario.estimator
        return cls.make(
            dt=scenario.dt,
            process_noise_std=np.asarray(cfg.process_noise_std, dtype=float),
            measurement_noise_std=np.asarray(cfg.measurement_noise_std, dtype=float),
            delay_steps=scenario.sensors.delay_steps,
            substeps=cfg.substeps,
            mass_scale_std=np.asarray(cfg.mass_scale_std, dtype=float),
            estimate_masses=bool(cfg.estimate_masses),
            mass_walk_std=float(cfg.mass_walk_std),
        )

    def replay(self, x0, P0, readings, u, *, full: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The filter run offline from the initial estimate x0 (4,) and its covariance P0 (4, 4) over logged
        readings (K, 2) and the applied torques u (K,) (u[k] on [t_k, t_k+1)), as the Drake system runs it: the
        estimates (K, 4) and covariances (K, 4, 4) of the state; ``full``: of the filter's whole state (size)."""
        x = self.initial_state(x0)
        P = self.initial_covariance(np.zeros(4))  # the mass scales' prior, if any; the state's is P0
        P[:4, :4] = P0
        xs, Ps = [], []
        for k, y in enumerate(readings):
            x, P = self.step(x, P, y, u[k - 1] if k else 0.0, first=k == 0)
            xs.append(x)
            Ps.append(P)
        xs, Ps = np.array(xs), np.array(Ps)
        return (xs, Ps) if full else (xs[:, :4], Ps[:, :4, :4])


def initial_covariance(initial_std) -> np.ndarray:
    """(4, 4) diag(initial_std^2): the covariance of the initial estimate's error (rad, rad/s)."""
    return np.diag(np.asarray(initial_std, dtype=float) ** 2)


class ExtendedKalmanFilterSystem(LeafSystem):
    """The EKF as a Drake system, updated every dt.

    Ports (as :class:`acrobot_drake.loop.estimator.KalmanFilterSystem`'s):
        input ``y`` (2): the encoder reading available at t_k, [q1, q2], rad.
        input ``u`` (1): the torque the plant receives, N*m; read at t_k it is that of
            [t_{k-1}, t_k).
        output ``x_hat`` (4): the estimate used at t_k, public order (direct feedthrough from
            ``y`` and ``u``).
        output ``posterior`` (size + size^2): the filter's state and covariance (row-major), computed once per
            sample (Drake caches an output port's value) and read by ``x_hat`` and the update.

    State: two discrete vectors, the filter's state (4, or 6 with the mass scales) and its covariance
    (16 or 36, row-major), the memory
    of :meth:`ExtendedKalmanFilter.step`.
    """

    def __init__(self, *, ekf: ExtendedKalmanFilter, initial_estimate: np.ndarray, initial_std: np.ndarray):
        """
        Args:
            ekf: the filter's constants.
            initial_estimate: (4,) the estimate before the first reading, public order, rad and rad/s.
            initial_std: (4,) standard deviations of its error, rad and rad/s (P_0 = diag(std^2)).
        """
        super().__init__()
        self._ekf = ekf
        self._dt = ekf.dt
        self._y = self.DeclareVectorInputPort("y", 2)
        self._u = self.DeclareVectorInputPort("u", 1)
        n = ekf.size
        self._x_memory = self.DeclareDiscreteState(ekf.initial_state(initial_estimate))
        self._P_memory = self.DeclareDiscreteState(ekf.initial_covariance(initial_std).ravel())
        self._posterior = self.DeclareVectorOutputPort("posterior", n + n * n, self._calc_posterior)
        self.DeclareVectorOutputPort("x_hat", 4, self._calc_estimate)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._update)

    @property
    def ekf(self) -> ExtendedKalmanFilter:
        return self._ekf

    def set_initial_estimate(self, context, initial_estimate: np.ndarray) -> None:
        """Starts this filter's run in ``context`` (its own) from another initial estimate (4,)."""
        context.get_mutable_discrete_state(self._x_memory).SetFromVector(self._ekf.initial_state(initial_estimate))

    def _calc_posterior(self, context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._x_memory).get_value()
        n = self._ekf.size
        P = context.get_discrete_state(self._P_memory).get_value().reshape(n, n)
        first = round(context.get_time() / self._dt) == 0
        x, P = self._ekf.step(x, P, self._y.Eval(context), float(self._u.Eval(context)[0]), first=first)
        output.SetFromVector(np.concatenate([x, P.ravel()]))

    def _calc_estimate(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._posterior.Eval(context)[:4])

    def _update(self, context, discrete_state) -> None:
        posterior = self._posterior.Eval(context)
        n = self._ekf.size
        discrete_state.get_mutable_vector(self._x_memory).SetFromVector(posterior[:n])
        discrete_state.get_mutable_vector(self._P_memory).SetFromVector(posterior[n:])
