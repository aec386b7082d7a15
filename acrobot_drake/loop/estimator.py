"""Linear quadratic estimation: a steady-state discrete Kalman filter on the angles.

The filter is designed on the upright zero-order-hold model (public order,
x in rad and rad/s, u in N*m, y the two joint angles in rad)::

    x_{k+1} = Ad x_k + Bd u_k + w_k,   w_k ~ N(0, W)
    y_k     = C x_k + v_k,             v_k ~ N(0, V),   C = [[1,0,0,0],[0,0,1,0]]

P is the stabilising solution of the filter's discrete algebraic Riccati
equation, the steady-state covariance of the *a priori* error x_k - x̂_{k|k-1}::

    P = Ad P Ad^T - Ad P C^T (C P C^T + V)^-1 C P Ad^T + W

and L = P C^T (C P C^T + V)^-1 is the measurement-update gain. Drake's
``DiscreteTimeSteadyStateKalmanFilter`` returns the predictor gain Ad L (a test
checks the two agree); P comes from SciPy's DARE solver.

Timing (the controller at t_k uses the filter's output at t_k):

- ``delay_steps = 0``, **current-estimate form**: the reading y_k of t_k is
  available at t_k, and the output is x̂_{k|k}: predict x̂_{k|k-1} = Ad x̂_{k-1|k-1}
  + Bd u_{k-1}, correct with y_k. Error covariance (I - L C) P.
- ``delay_steps = 1``, **predictor form**: at t_k only y_{k-1} is available;
  the output is x̂_{k|k-1}: correct x̂_{k-1|k-2} with y_{k-1}, then predict with
  u_{k-1}. Error covariance P.

u_{k-1} is the torque the plant actually received on [t_{k-1}, t_k): the
saturated, possibly delayed motor torque, never the controller's request.
Innovations y - C x̂ are wrapped to [-pi, pi], and so are the estimate's angles.

With ``estimator.kind: ekf`` the filter is instead the extended Kalman filter
on the nonlinear model (:mod:`acrobot_drake.loop.ekf`), with the same noise
model, ports and timing; this module's :class:`OutputFeedback` wires either.

In the Drake diagram the filter is :class:`KalmanFilterSystem`: its discrete
state is updated at t_k, and its output is computed from that state and its
inputs (direct feedthrough from ``y`` and ``u``), so that the controller's
update at t_k, which sees every system's state from before t_k's updates, reads
the estimate of t_k and not the one of t_{k-1}.
"""

import dataclasses

import numpy as np
import scipy.linalg
from pydrake.systems.estimators import DiscreteTimeSteadyStateKalmanFilter
from pydrake.systems.framework import BasicVector, LeafSystem

from acrobot_drake.checks import ScenarioError, check_bool, check_choice, check_int, check_positive, check_vector
from acrobot_drake.linearization import LinearModel
from acrobot_drake.loop.bus import LoopBus, LoopFeature, Signal
from acrobot_drake.loop.sensors import AngleEncoders, SensorConfig, noise_samples
from acrobot_drake.state import ANGLE_INDICES, wrap_angle, wrap_angles


#: The measurement matrix (2, 4): the encoders read q1 and q2 of [q1, q1dot, q2, q2dot].
@dataclasses.dataclass
class EstimatorConfig:
    """The steady-state discrete Kalman filter (LQE) on the angle readings.

    Designed on the upright zero-order-hold model x_{k+1} = Ad x_k + Bd u_k + w_k,
    y_k = C x_k + v_k (C picks q1, q2) with w ~ N(0, diag(process_noise_std^2))
    and v ~ N(0, diag(measurement_noise_std^2)). Disabled, every controller gets
    the true state (the paper's full state feedback).

    Attributes:
        enabled: feed the controllers the estimate instead of the true state.
        process_noise_std: (4,) per-step standard deviations of w, public order,
            in rad and rad/s; the filter's trust in its model.
        measurement_noise_std: (2,) standard deviations of v for q1 and q2,
            rad. An honest value is sqrt(noise_std^2 + delta^2 / 12) (the
            quantisation error is uniform on +-delta/2).
        initial_estimate: (4,) the estimate before the first reading, public
            order, rad and rad/s.
        kind: ``steady_state`` (the default: the steady-state filter above) or
            ``ekf``, the extended Kalman filter on the nonlinear model
            (:mod:`acrobot_drake.loop.ekf`), for runs far from upright (swing-up).
            Both use the noise model above, W per period.
        initial_std: (4,) ``ekf`` only: standard deviations of the initial
            estimate's error, rad and rad/s (P_0 = diag(initial_std^2)); the
            default 0.05 is the swing-up Monte Carlo's start perturbation.
        substeps: ``ekf`` only: RK4 steps per period in its prediction (>= 1).
        mass_scale_std: (2,) ``ekf`` only: the filter's uncertainty in each link's mass
            (dimensionless std of the scale on the link's mass and central inertia, as
            ``model_error.mass_scale`` applies it to the plant; 0.1: 10%). Each prediction
            adds to W what that uncertainty moves the predicted state by over the period,
            G_theta diag(mass_scale_std^2) G_theta^T (:mod:`acrobot_drake.loop.ekf`); the
            default 0 adds nothing.
        estimate_masses: ``ekf`` only: carry the two mass scales as states of the filter
            (a random walk; prior 0 with std ``mass_scale_std``, which must then be > 0)
            instead of widening W by them (:mod:`acrobot_drake.loop.ekf`).
        mass_walk_std: ``ekf`` only, with ``estimate_masses``: the per-period std of the
            mass scales' random walk (dimensionless, >= 0).
    """

    enabled: bool = False
    kind: str = "steady_state"
    process_noise_std: list[float] = dataclasses.field(default_factory=lambda: [1e-6, 3e-4, 1e-6, 3e-4])
    measurement_noise_std: list[float] = dataclasses.field(default_factory=lambda: [1e-3, 1e-3])
    initial_estimate: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0, 0.0])
    initial_std: list[float] = dataclasses.field(default_factory=lambda: [0.05, 0.05, 0.05, 0.05])
    substeps: int = 1
    mass_scale_std: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0])
    estimate_masses: bool = False
    mass_walk_std: float = 0.0


C_ANGLES: np.ndarray = np.eye(4)[list(ANGLE_INDICES)]

#: EstimatorConfig fields only the ``ekf`` kind reads (the steady-state filter refuses them set).
EKF_ONLY_FIELDS: tuple[str, ...] = ("initial_std", "substeps", "mass_scale_std", "estimate_masses", "mass_walk_std")

#: The estimator kinds: the steady-state filter designed at the upright, and the
#: extended Kalman filter on the nonlinear model (:mod:`acrobot_drake.loop.ekf`).
ESTIMATOR_KINDS: tuple[str, ...] = ("steady_state", "ekf")


@dataclasses.dataclass(frozen=True)
class KalmanDesign:
    """A steady-state Kalman filter for one linear model and noise model.

    Attributes:
        Ad: (4, 4), Bd: (4, 1) discrete model. C: (2, 4) measurement matrix.
        W: (4, 4) process noise covariance per step. V: (2, 2) measurement
            noise covariance, rad^2.
        P: (4, 4) steady-state a priori error covariance (DARE solution).
        L: (4, 2) measurement-update gain, x̂_{k|k} = x̂_{k|k-1} + L (y_k - C x̂_{k|k-1}).
        delay_steps: 0 (output x̂_{k|k}) or 1 (output x̂_{k|k-1}, readings one
            step old).
    """

    Ad: np.ndarray
    Bd: np.ndarray
    C: np.ndarray
    W: np.ndarray
    V: np.ndarray
    P: np.ndarray
    L: np.ndarray
    delay_steps: int

    @property
    def predictor_gain(self) -> np.ndarray:
        """(4, 2) Ad L: the gain of x̂_{k+1|k} = Ad x̂_{k|k-1} + Bd u_k + Ad L (y_k - C x̂_{k|k-1})."""
        return self.Ad @ self.L

    @property
    def error_covariance(self) -> np.ndarray:
        """(4, 4) steady-state covariance of x_k - (the filter's output at t_k)."""
        if self.delay_steps == 0:
            I_LC = np.eye(4) - self.L @ self.C
            # Joseph form: symmetric and equal to (I - L C) P at the optimal L.
            return I_LC @ self.P @ I_LC.T + self.L @ self.V @ self.L.T
        return self.P

    @property
    def error_dynamics(self) -> np.ndarray:
        """(4, 4) F with e_{k+1} = F e_k + (noise) for the output's error e."""
        if self.delay_steps == 0:
            return (np.eye(4) - self.L @ self.C) @ self.Ad
        return self.Ad - self.Ad @ self.L @ self.C

    def step(self, memory: np.ndarray, y: np.ndarray, u_previous: float, *, first: bool = False) -> np.ndarray:
        """One filter step at t_k, as the Drake system runs it.

        Args:
            memory: (4,) x̂_{k-1|k-1} (delay 0) or x̂_{k-1|k-2} (delay 1),
                public order.
            y: (2,) the reading available at t_k (of t_k for delay 0, of
                t_{k-1} for delay 1), rad.
            u_previous: torque applied on [t_{k-1}, t_k), N*m.
            first: True at t_0. With delay 1 no reading exists yet then, so
                the estimate is the initial estimate itself (``memory``): no
                correction with a reading that does not exist, no prediction.

        Returns:
            (4,) the estimate used at t_k, x̂_{k|k} or x̂_{k|k-1}, angles wrapped;
            it is also the next step's ``memory``.
        """
        memory = np.asarray(memory, dtype=float)
        y = np.asarray(y, dtype=float)
        if self.delay_steps == 1 and first:
            return wrap_angles(memory)
        if self.delay_steps == 0:
            prior = self.Ad @ memory + self.Bd[:, 0] * u_previous
            estimate = prior + self.L @ wrap_angle(y - self.C @ prior)
        else:
            corrected = memory + self.L @ wrap_angle(y - self.C @ memory)
            estimate = self.Ad @ corrected + self.Bd[:, 0] * u_previous
        return wrap_angles(estimate)

    def initial_memory(self, initial_estimate: np.ndarray) -> np.ndarray:
        """The memory that makes the first prior equal ``initial_estimate``
        with no torque before t = 0 (delay 0: Ad^-1 x̂_0, corrected at t_0 by
        the reading of t_0; delay 1: the estimate itself, used as it is at t_0,
        before any reading exists)."""
        x0 = np.asarray(initial_estimate, dtype=float)
        if self.delay_steps == 0:
            return np.linalg.solve(self.Ad, x0)
        return x0


def check_noise_model(process_noise_std, measurement_noise_std, delay_steps) -> tuple[np.ndarray, np.ndarray]:
    """Both filters' noise model as arrays: process noise std (4,) >= 0 (rad, rad/s), encoder noise std (2,) > 0
    (rad), readings 0 or 1 period late.

    Raises:
        ValueError: a bad size or value.
    """
    w = np.asarray(process_noise_std, dtype=float)
    v = np.asarray(measurement_noise_std, dtype=float)
    if w.shape != (4,) or v.shape != (2,) or not np.all(w >= 0) or not np.all(v > 0):
        raise ValueError(
            f"process_noise_std must be 4 values >= 0 and measurement_noise_std 2 values > 0, got {w}, {v}"
        )
    if delay_steps not in (0, 1):
        raise ValueError(f"delay_steps must be 0 or 1, got {delay_steps!r}")
    return w, v


def design_kalman(
    *, model: LinearModel, process_noise_std: np.ndarray, measurement_noise_std: np.ndarray, delay_steps: int
) -> KalmanDesign:
    """Designs the steady-state filter.

    Args:
        model: the upright discrete model (public order).
        process_noise_std: (4,) per-step standard deviations of w, rad and rad/s.
        measurement_noise_std: (2,) standard deviations of v, rad (> 0).
        delay_steps: 0 or 1 (see the module docstring).

    Raises:
        ValueError: a bad size or value, or no stabilising DARE solution.
    """
    w, v = check_noise_model(process_noise_std, measurement_noise_std, delay_steps)
    Ad, Bd, C = model.Ad, model.Bd, C_ANGLES
    W, V = np.diag(w**2), np.diag(v**2)
    # Drake's filter design requires (Ad^T, W) detectable (its check ends the
    # process instead of raising): W must excite every mode with |lambda| >= 1.
    from acrobot_drake.design import check_riccati_conditions

    try:
        check_riccati_conditions(Ad=Ad.T, Bd=C.T, Q=W)
    except ValueError:
        raise ValueError(
            "the process noise does not excite every unstable mode of the upright model (Drake's Kalman filter "
            "design needs it); give every state a process_noise_std > 0"
        ) from None
    try:
        P = scipy.linalg.solve_discrete_are(Ad.T, C.T, W, V)
    except (ValueError, np.linalg.LinAlgError) as e:
        raise ValueError(f"no stabilising Kalman filter for these noise levels: {e}") from None
    P = 0.5 * (P + P.T)
    L = P @ C.T @ np.linalg.inv(C @ P @ C.T + V)
    # Drake's gain is the predictor gain Ad L; use it as the check that both
    # solvers found the same stabilising solution.
    L_drake = np.asarray(DiscreteTimeSteadyStateKalmanFilter(Ad, C, W, V))
    if not np.allclose(Ad @ L, L_drake, rtol=1e-6, atol=1e-9 * max(1.0, np.abs(L_drake).max())):
        raise ValueError("the Kalman gains of SciPy's and Drake's Riccati solvers disagree (ill-posed noise model)")
    design = KalmanDesign(Ad=Ad, Bd=Bd, C=C, W=W, V=V, P=P, L=L, delay_steps=int(delay_steps))
    if not (np.all(np.isfinite(P)) and np.all(np.isfinite(L))):
        raise ValueError("the Kalman filter's Riccati solution is not finite (noise levels too extreme)")
    if np.abs(np.linalg.eigvals(design.error_dynamics)).max() >= 1.0:
        raise ValueError("the Kalman filter's error dynamics are not stable")
    return design


class KalmanFilterSystem(LeafSystem):
    """The steady-state Kalman filter as a Drake system, updated every dt.

    Ports:
        input ``y`` (2): the encoder reading available at t_k, [q1, q2], rad.
        input ``u`` (1): the torque the plant receives (after saturation and
            any delay), N*m; read at t_k it is the torque of [t_{k-1}, t_k).
        output ``x_hat`` (4): the estimate used at t_k, public order, rad and
            rad/s (direct feedthrough from ``y`` and ``u``; see the module
            docstring for why).

    State: one discrete vector (4), the filter's memory (see :meth:`KalmanDesign.step`).
    """

    def __init__(self, *, design: KalmanDesign, dt: float, initial_estimate: np.ndarray):
        """
        Args:
            design: the filter. dt: sample period, s.
            initial_estimate: (4,) estimate before the first reading, public order.
        """
        super().__init__()
        self._design = design
        self._dt = float(dt)
        self._y = self.DeclareVectorInputPort("y", 2)
        self._u = self.DeclareVectorInputPort("u", 1)
        self._memory = self.DeclareDiscreteState(design.initial_memory(initial_estimate))
        self.DeclareVectorOutputPort("x_hat", 4, self._calc_estimate)
        self.DeclarePeriodicDiscreteUpdateEvent(period_sec=float(dt), offset_sec=0.0, update=self._update)

    @property
    def design(self) -> KalmanDesign:
        return self._design

    def set_initial_estimate(self, context, initial_estimate: np.ndarray) -> None:
        """Starts this filter's run in ``context`` (its own) from another initial estimate (4,)."""
        memory = self._design.initial_memory(np.asarray(initial_estimate, dtype=float))
        context.get_mutable_discrete_state(self._memory).SetFromVector(memory)

    def _estimate(self, context) -> np.ndarray:
        memory = context.get_discrete_state(self._memory).get_value()
        first = round(context.get_time() / self._dt) == 0
        return self._design.step(memory, self._y.Eval(context), float(self._u.Eval(context)[0]), first=first)

    def _calc_estimate(self, context, output: BasicVector) -> None:
        output.SetFromVector(self._estimate(context))

    def _update(self, context, discrete_state) -> None:
        discrete_state.get_mutable_vector(self._memory).SetFromVector(self._estimate(context))


class OutputFeedback(LoopFeature):
    """Scenario fields ``sensors`` and ``estimator``: with ``estimator.enabled``,
    the controller sees the Kalman filter's estimate built from the encoders
    (and the torque the plant received) instead of the true state: the
    steady-state filter (``estimator.kind: steady_state``, the default) or the
    extended Kalman filter (``ekf``, :mod:`acrobot_drake.loop.ekf`), either
    added as the system ``kalman_filter``.

    Logs ``x_hat`` (CSV columns ``q1_hat`` .. ``q2dot_hat``) and ``y`` (the
    reading the filter used at t_k, columns ``y_q1``, ``y_q2``; with one-sample-
    late encoders the row of t_0 holds 0, a reading the filter does not use).
    """

    fields = ("sensors", "estimator")

    def validate(self, scenario) -> None:
        sensors, estimator = scenario.sensors, scenario.estimator
        check_int(sensors.counts_per_revolution, "sensors.counts_per_revolution", minimum=0)
        check_positive(sensors.noise_std, "sensors.noise_std (rad)", allow_zero=True)
        check_int(sensors.delay_steps, "sensors.delay_steps", minimum=0, maximum=1)
        check_bool(estimator.enabled, "estimator.enabled")
        check_choice(estimator.kind, "estimator.kind", ESTIMATOR_KINDS)
        check_vector(estimator.initial_std, "estimator.initial_std", 4, nonnegative=True)
        check_int(estimator.substeps, "estimator.substeps", minimum=1)
        mass_std = check_vector(estimator.mass_scale_std, "estimator.mass_scale_std", 2, nonnegative=True)
        check_bool(estimator.estimate_masses, "estimator.estimate_masses")
        check_positive(estimator.mass_walk_std, "estimator.mass_walk_std", allow_zero=True)
        if estimator.estimate_masses and not np.all(mass_std > 0):
            raise ScenarioError(
                f"estimator.estimate_masses needs estimator.mass_scale_std > 0 (the prior std of the mass scales), "
                f"got {estimator.mass_scale_std!r}"
            )
        if estimator.mass_walk_std != 0 and not estimator.estimate_masses:
            raise ScenarioError("estimator.mass_walk_std is set but applies only with estimator.estimate_masses: true")
        if estimator.kind != "ekf":
            # The steady-state filter has no covariance to start or model to integrate:
            # these settings would silently do nothing.
            defaults = EstimatorConfig()
            for name in EKF_ONLY_FIELDS:
                if getattr(estimator, name) != getattr(defaults, name):
                    raise ScenarioError(f"estimator.{name} is set but applies only to estimator.kind: ekf")
        if not estimator.enabled and sensors != SensorConfig():
            # Without the filter the controllers see the true state: sensor
            # settings would silently do nothing.
            raise ScenarioError("sensors are set but estimator.enabled is false; the sensors feed only the estimator")
        check_vector(estimator.process_noise_std, "estimator.process_noise_std", 4, nonnegative=True)
        check_vector(estimator.measurement_noise_std, "estimator.measurement_noise_std", 2, positive=True)
        check_vector(estimator.initial_estimate, "estimator.initial_estimate", 4)
        if estimator.enabled and estimator.kind == "ekf":
            return  # the noise vectors are checked above; the EKF needs no Riccati solution
        if estimator.enabled:
            from acrobot_drake.linearization import upright_linear_model

            try:
                design_kalman(
                    model=upright_linear_model(scenario.dt),
                    process_noise_std=np.asarray(estimator.process_noise_std, dtype=float),
                    measurement_noise_std=np.asarray(estimator.measurement_noise_std, dtype=float),
                    delay_steps=sensors.delay_steps,
                )
            except ValueError as e:
                raise ScenarioError(f"estimator.process_noise_std / measurement_noise_std: {e}") from None

    def wire(self, bus: LoopBus, scenario) -> None:
        if not scenario.estimator.enabled:
            return
        from acrobot_drake.linearization import upright_linear_model

        sensors, cfg = scenario.sensors, scenario.estimator
        encoders = bus.add(
            "encoders",
            AngleEncoders(
                dt=bus.dt,
                counts_per_revolution=sensors.counts_per_revolution,
                noise_std=sensors.noise_std,
                delay_steps=sensors.delay_steps,
                # One draw per logged sample: t_0 .. t_K.
                noise=noise_samples(seed=scenario.seed, std=sensors.noise_std, count=scenario.num_steps + 1),
            ),
        )
        if cfg.kind == "ekf":
            from acrobot_drake.loop.ekf import ExtendedKalmanFilter, ExtendedKalmanFilterSystem

            estimator = bus.add(
                "kalman_filter",
                ExtendedKalmanFilterSystem(
                    ekf=ExtendedKalmanFilter.for_scenario(scenario),
                    initial_estimate=np.asarray(cfg.initial_estimate, dtype=float),
                    initial_std=np.asarray(cfg.initial_std, dtype=float),
                ),
            )
        else:
            design = design_kalman(
                model=upright_linear_model(bus.dt),
                process_noise_std=np.asarray(cfg.process_noise_std, dtype=float),
                measurement_noise_std=np.asarray(cfg.measurement_noise_std, dtype=float),
                delay_steps=sensors.delay_steps,
            )
            estimator = bus.add(
                "kalman_filter",
                KalmanFilterSystem(
                    design=design, dt=bus.dt, initial_estimate=np.asarray(cfg.initial_estimate, dtype=float)
                ),
            )
        bus.builder.Connect(bus.feedback, encoders.get_input_port())
        bus.builder.Connect(encoders.GetOutputPort("y"), estimator.GetInputPort("y"))
        bus.builder.Connect(bus.applied, estimator.GetInputPort("u"))
        bus.feedback = estimator.GetOutputPort("x_hat")
        names = ("q1", "q1dot", "q2", "q2dot")
        bus.signals.append(Signal("x_hat", bus.feedback, tuple(f"{n}_hat" for n in names)))
        bus.systems["kalman_filter"], bus.systems["encoders"] = estimator, encoders
        bus.signals.append(Signal("y", encoders.GetOutputPort("y"), ("y_q1", "y_q2")))

    def configure(self, bus: LoopBus, root_context, scenario) -> None:
        """A run's own seed and initial estimate (a diagram built once runs many)."""
        if not scenario.estimator.enabled:
            return
        encoders, kalman = bus.systems["encoders"], bus.systems["kalman_filter"]
        noise = noise_samples(seed=scenario.seed, std=scenario.sensors.noise_std, count=scenario.num_steps + 1)
        encoders.set_noise(encoders.GetMyMutableContextFromRoot(root_context), noise)
        kalman.set_initial_estimate(
            kalman.GetMyMutableContextFromRoot(root_context), scenario.estimator.initial_estimate
        )
