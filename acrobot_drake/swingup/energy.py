"""The acrobot's rigid-body terms and energy in closed form, from the URDF's parameters.

Public state x = [q1, q1dot, q2, q2dot] (rad, rad/s): q1 is link 1's angle from
upright, q2 the elbow angle relative to link 1, q = 0 upright, hanging down is
q1 = pi, q2 = 0. The equations of motion are

    M(q2) qddot + h(q, qdot) = [0, 1]^T u,        h = C(q, qdot) qdot - tau_g(q)

with u the elbow torque in N*m. With

    a1 = m1 Lc1^2 + m2 L1^2 + J1,  a2 = m2 Lc2^2 + J2,  a3 = m2 L1 Lc2     (kg*m^2)
    a4 = (m1 Lc1 + m2 L1) g,       a5 = m2 Lc2 g                            (N*m)

(J1, J2 about each centre of mass) the terms are

    M = [[a1 + a2 + 2 a3 cos q2, a2 + a3 cos q2], [a2 + a3 cos q2, a2]]
    C qdot = a3 sin q2 [-(2 q1dot q2dot + q2dot^2), q1dot^2]
    tau_g = [a4 sin q1 + a5 sin(q1 + q2), a5 sin(q1 + q2)]

and the energy E = 1/2 qdot^T M qdot + a4 cos q1 + a5 cos(q1 + q2) J, whose zero
of potential is the shoulder's height (as Drake's ``CalcPotentialEnergy`` for
this URDF, whose shoulder is at the world origin). Upright at rest E = a4 + a5.
The tests check M, h and E against Drake's plant at random states.

Frictionless (the URDF has no joint damping), so dE/dt = q2dot * u exactly: the
power of the only actuated joint.
"""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from acrobot_drake.plant import PhysicalParameters


@dataclasses.dataclass(frozen=True)
class AcrobotModel:
    """The lumped parameters a1..a5 (see the module docstring), built from the plant's.

    Attributes:
        a1, a2, a3: kg*m^2. a4, a5: N*m (a torque per unit sine).
    """

    a1: float
    a2: float
    a3: float
    a4: float
    a5: float

    @classmethod
    def from_parameters(cls, p: PhysicalParameters) -> AcrobotModel:
        """From :func:`acrobot_drake.plant.physical_parameters` (never re-typed numbers)."""
        return cls(
            a1=p.m1 * p.Lc1**2 + p.m2 * p.L1**2 + p.J1,
            a2=p.m2 * p.Lc2**2 + p.J2,
            a3=p.m2 * p.L1 * p.Lc2,
            a4=(p.m1 * p.Lc1 + p.m2 * p.L1) * p.g,
            a5=p.m2 * p.Lc2 * p.g,
        )

    @property
    def upright_energy(self) -> float:
        """E at the upright at rest (x = 0), J: the swing-up's desired energy."""
        return self.a4 + self.a5

    def mass_matrix(self, q2: float) -> np.ndarray:
        """M(q2), (2, 2), kg*m^2."""
        c = math.cos(q2)
        m12 = self.a2 + self.a3 * c
        return np.array([[self.a1 + self.a2 + 2.0 * self.a3 * c, m12], [m12, self.a2]])

    def terms(self, x) -> tuple[float, float, float, float, float]:
        """(M11, M12, M22, h1, h2) at public state x (4,), floats (kg*m^2, N*m).

        h = C(q, qdot) qdot - tau_g(q): M qddot + h = [0, u].
        """
        q1, w1, q2, w2 = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        c2, s2 = math.cos(q2), math.sin(q2)
        s1, s12 = math.sin(q1), math.sin(q1 + q2)
        m11 = self.a1 + self.a2 + 2.0 * self.a3 * c2
        m12 = self.a2 + self.a3 * c2
        h1 = -self.a3 * s2 * (2.0 * w1 * w2 + w2 * w2) - self.a4 * s1 - self.a5 * s12
        h2 = self.a3 * s2 * w1 * w1 - self.a5 * s12
        return m11, m12, self.a2, h1, h2

    def bias(self, x) -> np.ndarray:
        """h = C(q, qdot) qdot - tau_g(q), (2,), N*m."""
        _, _, _, h1, h2 = self.terms(x)
        return np.array([h1, h2])

    def energy(self, x) -> float:
        """Kinetic + potential energy at public state x (4,), J (zero of potential at the shoulder)."""
        q1, w1, q2, w2 = float(x[0]), float(x[1]), float(x[2]), float(x[3])
        c2 = math.cos(q2)
        kinetic = 0.5 * ((self.a1 + self.a2 + 2.0 * self.a3 * c2) * w1 * w1 + 2.0 * (self.a2 + self.a3 * c2) * w1 * w2)
        kinetic += 0.5 * self.a2 * w2 * w2
        return kinetic + self.a4 * math.cos(q1) + self.a5 * math.cos(q1 + q2)

    def energy_error(self, x) -> float:
        """E(x) - E(upright), J: negative below the upright's energy (hanging at rest: -2 (a4 + a5))."""
        return self.energy(x) - self.upright_energy

    def accelerations(self, x, u: float) -> tuple[float, float]:
        """(q1ddot, q2ddot), rad/s^2, under elbow torque u (N*m): the 2x2 solve by hand."""
        m11, m12, m22, h1, h2 = self.terms(x)
        det = m11 * m22 - m12 * m12
        r1, r2 = -h1, u - h2
        return (m22 * r1 - m12 * r2) / det, (m11 * r2 - m12 * r1) / det

    def derivative(self, x, u: float) -> tuple[float, float, float, float]:
        """xdot = [q1dot, q1ddot, q2dot, q2ddot] (public order) under torque u, N*m."""
        a1, a2 = self.accelerations(x, u)
        return float(x[1]), a1, float(x[3]), a2


def model_from_urdf() -> AcrobotModel:
    """The model of the project's URDF (``acrobot_drake.plant.make_plant``)."""
    from acrobot_drake.plant import make_plant, physical_parameters

    return AcrobotModel.from_parameters(physical_parameters(make_plant()))
