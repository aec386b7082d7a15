"""Spong's energy-shaping swing-up with collocated partial feedback linearisation.

The law (public state x = [q1, q1dot, q2, q2dot], q = 0 upright; see
:mod:`acrobot_drake.swingup.energy` for M, h and E):

    E~    = E(x) - E(upright)                              energy error, J
    u_e   = -k_e E~ q2dot                                   energy pumping through the torque, N*m
    a_e   = clip(-k_s E~ sin q1, -a_max, a_max)             energy regulation through the elbow, rad/s^2
    y     = -k_p q2 - k_d q2dot + a_e                       desired elbow acceleration, rad/s^2
    u_pfl = mbar(q2) y + h2 - (M12 / M11) h1                collocated PFL: makes q2ddot = y
    u     = clip(u_pfl + u_e, -torque_limit, torque_limit)

with mbar = M22 - M12^2 / M11 > 0 (q2 wrapped to [-pi, pi] for the PD term).
k_s = 0 gives the structure of Drake's ``AcrobotSpongController`` (u_e plus the
PFL of a PD). The a_e term is this project's variant of Spong's (1995) energy
term in the desired elbow acceleration (Spong uses k E~ q1dot): once the links
are nearly aligned (q2 ~ 0), u ~ h2 - (M12/M11) h1 = c sin q1 with c = 2.45 N*m here,
so dE/dt = q2dot u ~ c sin(q1) q2dot, and driving the elbow against E~ sin q1
removes an energy error at a rate ~ E~ sin^2 q1. u_e alone stalls there (q2dot ~ 0).

Why it pumps: the acrobot is frictionless, so dE/dt = q2dot * u (the power of the
only actuated joint). Unclipped,

    dE~/dt = q2dot * u_pfl - k_e E~ q2dot^2.

With the PFL off (``pfl=False``, u = u_e) this is dE~/dt = -k_e E~ q2dot^2, so
E~(t) = E~(0) exp(-k_e * integral of q2dot^2 dt): |E~| never grows and falls
wherever the elbow moves (a test checks this along a Drake simulation). The PD
term folds the links together (q2 -> 0), so the acrobot tends to a rigid
pendulum carrying the upright's energy, whose orbit passes through the upright,
where a balancing controller takes over. Holding the links aligned on that
orbit (q2 = 0) costs |h2 - (M12 / M11) h1| = |(a2 + a3)(a4 + a5) / (a1 + a2 + 2 a3) - a5| |sin q1|,
at most 2.45 N*m on the URDF acrobot, which is why a few N*m can suffice; a low k_p keeps
the PFL's demand within the motor.

The class holds constants only; :meth:`SpongSwingUp.torque` is a pure function of x.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from acrobot_drake.swingup.energy import AcrobotModel


@dataclasses.dataclass(frozen=True)
class SwingUpGains:
    """Gains of the swing-up law (plain data: YAML/JSON-able).

    Attributes:
        energy_gain: k_e, N*m per (J * rad/s) of E~ * q2dot.
        energy_sine_gain: k_s, rad/s^2 per J of E~ * sin q1.
        energy_sine_limit: a_max, rad/s^2 (inf for no clip of k_s E~ sin q1).
        kp: PFL stiffness k_p, 1/s^2 (desired q2ddot per rad of q2).
        kd: PFL damping k_d, 1/s (desired q2ddot per rad/s of q2dot).
        top_kp: the PFL stiffness at the upright, 1/s^2 (None: kp everywhere); the stiffness at q1 is
            kp + (top_kp - kp) w(q1), w(q1) = ((1 + cos q1) / 2)^top_power (1 at the upright, 0 hanging).
        top_power: the exponent of w (dimensionless, > 0): how close to the upright top_kp applies.
        torque_limit: |u| <= this, N*m (inf for none).
        pfl: include the collocated PFL term u_pfl (False: pure energy pumping u = u_e).
    """

    energy_gain: float = 1.0
    energy_sine_gain: float = 0.0
    energy_sine_limit: float = math.inf
    kp: float = 1.0
    kd: float = 1.0
    top_kp: float | None = None
    top_power: float = 16.0
    torque_limit: float = 5.0
    pfl: bool = True

    def __post_init__(self):
        if not self.energy_sine_limit > 0:
            raise ValueError(f"energy_sine_limit must be > 0 rad/s^2, got {self.energy_sine_limit!r}")
        for name in ("energy_gain", "energy_sine_gain", "kp", "kd"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
                raise ValueError(f"{name} must be a finite number >= 0, got {value!r}")
        if not (isinstance(self.torque_limit, (int, float)) and self.torque_limit > 0):
            raise ValueError(f"torque_limit must be > 0 N*m (inf for none), got {self.torque_limit!r}")
        if self.top_kp is not None and not (math.isfinite(self.top_kp) and self.top_kp >= 0):
            raise ValueError(f"top_kp must be a finite number >= 0 (or None), got {self.top_kp!r}")
        if not (math.isfinite(self.top_power) and self.top_power > 0):
            raise ValueError(f"top_power must be a finite number > 0, got {self.top_power!r}")

    def stiffness(self, q1: float) -> float:
        """The PFL stiffness at link 1's angle q1 (rad), 1/s^2: kp hanging, top_kp at the upright."""
        if self.top_kp is None:
            return self.kp
        return self.kp + (self.top_kp - self.kp) * ((1.0 + math.cos(q1)) / 2.0) ** self.top_power


def _wrap(angle: float) -> float:
    return angle - 2.0 * math.pi * round(angle / (2.0 * math.pi))


@dataclasses.dataclass(frozen=True)
class SpongSwingUp:
    """The swing-up law for one model and one set of gains (constants only).

    Attributes:
        model: the acrobot's lumped parameters (from the URDF).
        gains: the law's gains and torque limit.
    """

    model: AcrobotModel
    gains: SwingUpGains

    def terms(self, x, energy_offset: float = 0.0) -> tuple[float, float, float]:
        """(u_e, u_pfl, E~) at public state x (4,): N*m, N*m, J; u_pfl = 0 with ``pfl=False``.

        E~ = E(x) - E(upright) - energy_offset: the law regulates the energy to the model's upright
        energy plus the offset (J; :class:`TopEnergyAdapter` sets it from observed passes).
        """
        m = self.model
        e_tilde = m.energy_error(x) - energy_offset
        q2, w2 = _wrap(float(x[2])), float(x[3])
        u_e = -self.gains.energy_gain * e_tilde * w2
        if not self.gains.pfl:
            return u_e, 0.0, e_tilde
        m11, m12, m22, h1, h2 = m.terms(x)
        pump = -self.gains.energy_sine_gain * e_tilde * math.sin(float(x[0]))
        pump = min(max(pump, -self.gains.energy_sine_limit), self.gains.energy_sine_limit)
        y = -self.gains.stiffness(float(x[0])) * q2 - self.gains.kd * w2 + pump
        mbar = m22 - m12 * m12 / m11
        u_pfl = mbar * y + h2 - (m12 / m11) * h1
        return u_e, u_pfl, e_tilde

    def unclipped_torque(self, x, energy_offset: float = 0.0) -> float:
        """u_pfl + u_e at x, N*m (before the torque limit)."""
        u_e, u_pfl, _ = self.terms(x, energy_offset)
        return u_e + u_pfl

    def torque(self, x, energy_offset: float = 0.0) -> float:
        """The law's elbow torque at public state x (4,), N*m, clipped to +-torque_limit."""
        limit = self.gains.torque_limit
        return float(np.clip(self.unclipped_torque(x, energy_offset), -limit, limit))


#: Length of the adapter's memory: [energy offset (J), previous q1 (rad), previous q1dot (rad/s), have previous].
ADAPTER_MEMORY_SIZE = 4


@dataclasses.dataclass(frozen=True)
class TopEnergyAdapter:
    """Adapts the energy the law regulates to from the passes it observes near the upright (constants only).

    Why: the law's E is the model's. Under model error the model's energy is not conserved by the plant, and
    the law settles on an orbit that passes the upright with a steady energy error (measured in the project's
    loop without this adaptation, the top stiffness or a capture, link 2 10% heavier, seed 11's first start:
    +0.13 to +0.14 J at every pass, 3.6 s apart, the elbow 0.14-0.19 rad off, never in the hand-off set). At a pass
    with the links aligned the model's E~ measures the miss directly: at a turning point below the upright
    (q1dot = 0) E~ = (a4 + a5)(cos q1 - 1) < 0 (too little energy), crossing the upright (q1 = 0)
    E~ = 1/2 M11 q1dot^2 > 0 (too much); the plant's values differ only by the parameters' ratio, with the same
    sign. So at each such event the offset integrates the miss: offset <- clip(offset - gain * E~, +-limit).

    An event is a sample with cos q1 > 1/2 (upper half) at which q1 changed sign (|q1| < 1 rad) or q1dot did
    since the previous sample, with |E~| < energy_gate (the pumping has converged) and |q2| < q2_gate (links
    aligned, so the pendulum picture holds).

    Memory (plain array, :data:`ADAPTER_MEMORY_SIZE`): [offset J, previous q1, previous q1dot, have previous];
    :meth:`initial` is a fresh run's.

    Attributes:
        model: the law's model. gain: dimensionless (0: no adaptation). energy_gate: J. q2_gate: rad.
        limit: |offset| <= this, J.
    """

    model: AcrobotModel
    gain: float = 0.5
    energy_gate: float = 1.5
    q2_gate: float = 0.1
    limit: float = 5.0

    @staticmethod
    def initial() -> np.ndarray:
        """A fresh run's memory: offset 0, no previous sample."""
        return np.zeros(ADAPTER_MEMORY_SIZE)

    def step(self, memory, x) -> np.ndarray:
        """The memory after observing the wrapped public state x (4,) at a sample."""
        offset, prev_q1, prev_w1, have_prev = (float(v) for v in memory)
        q1, w1, q2 = float(x[0]), float(x[1]), _wrap(float(x[2]))
        if have_prev and self.gain > 0 and math.cos(q1) > 0.5:
            crossed = (prev_q1 * q1 < 0 and abs(q1) < 1.0) or prev_w1 * w1 < 0
            e_tilde = self.model.energy_error(x)
            if crossed and abs(e_tilde) < self.energy_gate and abs(q2) < self.q2_gate:
                offset = min(max(offset - self.gain * e_tilde, -self.limit), self.limit)
        return np.array([offset, q1, w1, 1.0])


@dataclasses.dataclass(frozen=True)
class SwingUpPolicy:
    """What the swing-up mode applies (constants only): the law with its adapted energy, and the capture.

    At a sample, with x the wrapped public state and V = x^T P x:

        memory <- adapter.step(memory, x)
        u = clip(-K x, +-limit)                   if V <= capture_factor * rho   (capture)
        u = law.torque(x, energy_offset=memory[0]) otherwise

    The capture is not the hand-off: it is a balancing law run as part of the swing-up, in a set larger
    than the certified one and not proven (capture_factor * rho), to steer a state passing near the upright
    into the certified set {V <= rho}; only entering that set hands off (the controller's rule). If the
    capture fails the state leaves it and the law pumps again. :meth:`step` captures with the clipped LQR;
    the ``swingup`` controller can capture with the RTI NMPC instead, whose plan is state it keeps in its
    Context (:mod:`acrobot_drake.controllers.swingup`). capture_factor = 1 turns it off (the
    hand-off catches the state first).

    Attributes:
        law: the swing-up law (its gains' torque limit is the limit). adapter: the energy adaptation.
        K: (4,) the LQR gain, public order, N*m per unit state. P: (4, 4) and rho: the certified set.
        capture_factor: dimensionless, >= 1.
    """

    law: SpongSwingUp
    adapter: TopEnergyAdapter
    K: np.ndarray
    P: np.ndarray
    rho: float
    capture_factor: float = 30.0

    def in_capture(self, x) -> bool:
        """Whether the wrapped public state x (4,) is in the capture's set {x^T P x <= capture_factor * rho}."""
        x = np.asarray(x, dtype=float)
        return float(x @ self.P @ x) <= self.capture_factor * self.rho

    def clipped_lqr(self, x) -> float:
        """clip(-K x, +-limit) at the wrapped public state x (4,), N*m."""
        limit = self.law.gains.torque_limit
        return float(np.clip(-np.asarray(self.K, dtype=float) @ np.asarray(x, dtype=float), -limit, limit))

    def step(self, x, memory) -> tuple[float, np.ndarray, bool]:
        """(u N*m, new memory, captured) at the wrapped public state x (4,), with the clipped-LQR capture."""
        x = np.asarray(x, dtype=float)
        memory = self.adapter.step(memory, x)
        if self.in_capture(x):
            return self.clipped_lqr(x), memory, True
        return self.law.torque(x, energy_offset=float(memory[0])), memory, False


#: The shipped gains at 5 N*m. k_e, k_s, a_max, k_p and k_d come from an earlier seeded random search; the
#: gain map (``python -m acrobot_drake.swingup.gainmap``, docs/swingup.md) measures them against their
#: neighbours through the project's loop. k_top and n were chosen by the Monte Carlo comparison in docs/swingup.md.
SHIPPED_GAINS = SwingUpGains(
    energy_gain=1.14,
    energy_sine_gain=15.0,
    energy_sine_limit=math.inf,
    kp=3.77,
    kd=8.64,
    top_kp=50.0,
    top_power=16.0,
    torque_limit=5.0,
)
#: The shipped capture: the RTI NMPC below 100 x the certified level (not proven; it steers into the set).
SHIPPED_CAPTURE = "nmpc"
SHIPPED_CAPTURE_FACTOR = 100.0
#: The shipped energy adaptation (TopEnergyAdapter's fields but the model).
SHIPPED_ADAPTER = {"gain": 0.5, "energy_gate": 1.5, "q2_gate": 0.1, "limit": 5.0}
