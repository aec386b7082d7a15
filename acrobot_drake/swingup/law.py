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
Measured on the plain simulation from a start on the rigid-pendulum orbit with
E~ = 0.77 J (k_p = 10, k_d = 6): Spong's +k E~ q1dot made E~ grow (to 1.6 J in 12 s
at k = 0.3), the opposite sign let it fall slowly (to 0.12 J in 14 s at k = 1), and
-k_s E~ sin q1 at k_s = 10 entered the certified set at 12 s.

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
        torque_limit: |u| <= this, N*m (inf for none).
        pfl: include the collocated PFL term u_pfl (False: pure energy pumping u = u_e).
    """

    energy_gain: float = 1.0
    energy_sine_gain: float = 0.0
    energy_sine_limit: float = math.inf
    kp: float = 1.0
    kd: float = 1.0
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

    def terms(self, x) -> tuple[float, float, float]:
        """(u_e, u_pfl, E~) at public state x (4,): N*m, N*m, J; u_pfl = 0 with ``pfl=False``."""
        m = self.model
        e_tilde = m.energy_error(x)
        q2, w2 = _wrap(float(x[2])), float(x[3])
        u_e = -self.gains.energy_gain * e_tilde * w2
        if not self.gains.pfl:
            return u_e, 0.0, e_tilde
        m11, m12, m22, h1, h2 = m.terms(x)
        pump = -self.gains.energy_sine_gain * e_tilde * math.sin(float(x[0]))
        pump = min(max(pump, -self.gains.energy_sine_limit), self.gains.energy_sine_limit)
        y = -self.gains.kp * q2 - self.gains.kd * w2 + pump
        mbar = m22 - m12 * m12 / m11
        u_pfl = mbar * y + h2 - (m12 / m11) * h1
        return u_e, u_pfl, e_tilde

    def unclipped_torque(self, x) -> float:
        """u_pfl + u_e at x, N*m (before the torque limit)."""
        u_e, u_pfl, _ = self.terms(x)
        return u_e + u_pfl

    def torque(self, x) -> float:
        """The law's elbow torque at public state x (4,), N*m, clipped to +-torque_limit."""
        limit = self.gains.torque_limit
        return float(np.clip(self.unclipped_torque(x), -limit, limit))
