"""The acrobot's continuous dynamics, analytic, with Jacobians, and an RK4 step with its Jacobians.

Public state order throughout: x = [q1, q1dot, q2, q2dot] (rad, rad/s), u = elbow torque (N*m).
q = 0 is upright; q1 is link 1's angle from the upright vertical, q2 the elbow angle relative to
link 1 (see ``models/acrobot.urdf``).

The equations of motion (Lagrange, angles from upright)::

    M(q) qddot + C(q, qdot) qdot = tau_g(q) - D qdot + b u

    M = [[I1 + I2 + m2 L1^2 + 2 m2 L1 Lc2 cos q2 + r1,  I2 + m2 L1 Lc2 cos q2],
         [I2 + m2 L1 Lc2 cos q2,                          I2 + r2            ]]
    C qdot = m2 L1 Lc2 sin q2 * [-2 q1dot q2dot - q2dot^2, q1dot^2]
    tau_g = [g (m1 Lc1 + m2 L1) sin q1 + g m2 Lc2 sin(q1 + q2), g m2 Lc2 sin(q1 + q2)]

with I_i = J_i + m_i Lc_i^2 the inertias about the joints, D = diag(b1, b2) the joints' viscous
damping, r_i the actuators' reflected inertias and b the actuation matrix (Drake's
``MakeActuationMatrix``: [0, 1], the elbow). Every number is read from the URDF plant
(:meth:`AcrobotModel.from_plant`), none re-typed; a test checks f against the MultibodyPlant's
``EvalTimeDerivatives``.

Everything is vectorised over leading batch dimensions: x (..., 4), u (...), so a horizon of
nodes is linearised in one batched evaluation.
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.multibody.plant import MultibodyPlant

from acrobot_drake.plant import make_plant, physical_parameters


@dataclasses.dataclass(frozen=True)
class AcrobotModel:
    """The acrobot's parameters as the URDF plant holds them, and its dynamics (SI units).

    Attributes:
        m1, m2: link masses, kg. L1: shoulder-to-elbow distance, m.
        Lc1, Lc2: joint-to-centre-of-mass distances, m.
        J1, J2: inertias about each centre of mass, about the joint axis, kg*m^2.
        g: gravitational acceleration, m/s^2.
        b1, b2: viscous damping of the shoulder and elbow joints, N*m*s/rad (0 in the URDF).
        r1, r2: reflected rotor inertia on the shoulder and elbow, kg*m^2 (0 in the URDF).
        act1, act2: generalised torque on the shoulder and elbow per unit input u (Drake's
            actuation matrix; [0, 1] here: only the elbow is actuated).
    """

    m1: float
    m2: float
    L1: float
    Lc1: float
    Lc2: float
    J1: float
    J2: float
    g: float
    b1: float = 0.0
    b2: float = 0.0
    r1: float = 0.0
    r2: float = 0.0
    act1: float = 0.0
    act2: float = 1.0

    @classmethod
    def from_plant(cls, plant: MultibodyPlant | None = None) -> AcrobotModel:
        """Reads every parameter from a finalised plant (default: ``acrobot_drake.plant.make_plant()``)."""
        plant = plant or make_plant()
        p = physical_parameters(plant)
        joints = [plant.GetJointByName("shoulder"), plant.GetJointByName("elbow")]
        damping = [float(j.default_damping()) for j in joints]
        reflected = [0.0, 0.0]
        velocity_index = {j.velocity_start(): i for i, j in enumerate(joints)}
        for index in plant.GetJointActuatorIndices():
            actuator = plant.get_joint_actuator(index)
            reflected[velocity_index[actuator.joint().velocity_start()]] += float(actuator.default_reflected_inertia())
        B = np.asarray(plant.MakeActuationMatrix(), dtype=float)  # (2, 1), Drake velocity order
        if B.shape != (2, 1):
            raise ValueError(f"expected one actuator on two joints, got an actuation matrix of shape {B.shape}")
        act = [float(B[joints[i].velocity_start(), 0]) for i in range(2)]
        return cls(
            m1=p.m1,
            m2=p.m2,
            L1=p.L1,
            Lc1=p.Lc1,
            Lc2=p.Lc2,
            J1=p.J1,
            J2=p.J2,
            g=p.g,
            b1=damping[0],
            b2=damping[1],
            r1=reflected[0],
            r2=reflected[1],
            act1=act[0],
            act2=act[1],
        )

    # Derived constants (cheap; recomputed per call rather than cached, the dataclass is frozen).
    def _constants(self):
        I1 = self.J1 + self.m1 * self.Lc1**2
        I2 = self.J2 + self.m2 * self.Lc2**2
        a = I1 + I2 + self.m2 * self.L1**2 + self.r1  # M11 without the cos q2 term
        d = I2  # M12 without the cos q2 term
        e = I2 + self.r2  # M22
        bb = self.m2 * self.L1 * self.Lc2  # coupling coefficient, kg*m^2
        g1 = self.g * (self.m1 * self.Lc1 + self.m2 * self.L1)  # N*m
        g2 = self.g * self.m2 * self.Lc2  # N*m
        return a, d, e, bb, g1, g2

    def f(self, x: np.ndarray, u: np.ndarray | float) -> np.ndarray:
        """xdot = f(x, u).

        Args:
            x: (..., 4) public state(s). u: (...) or scalar, N*m.

        Returns:
            (..., 4) time derivative [q1dot, q1ddot, q2dot, q2ddot] (rad/s, rad/s^2).
        """
        return self.f_and_jacobians(x, u, jacobians=False)[0]

    def f_and_jacobians(self, x: np.ndarray, u: np.ndarray | float, *, jacobians: bool = True):
        """xdot = f(x, u) and its analytic Jacobians.

        Args:
            x: (..., 4) public state(s). u: (...) or scalar, N*m.
            jacobians: False skips them (returns None in their place).

        Returns:
            (xdot (..., 4), J (..., 4, 5)) with J = [df/dx | df/du]: J[..., :, :4] = df/dx,
            J[..., :, 4] = df/du.
        """
        x = np.asarray(x, dtype=float)
        u = np.asarray(u, dtype=float)  # broadcasts in the arithmetic below
        a, d, e, bb, g1, g2 = self._constants()
        q1, v1, q2, v2 = x[..., 0], x[..., 1], x[..., 2], x[..., 3]
        q12 = q1 + q2
        s1, s2, c2, s12 = np.sin(q1), np.sin(q2), np.cos(q2), np.sin(q12)
        hs, hc = bb * s2, bb * c2
        M11 = a + 2.0 * hc
        M12 = d + hc
        inv_det = 1.0 / (M11 * e - M12 * M12)
        i11, i12, i22 = e * inv_det, -M12 * inv_det, M11 * inv_det  # M^-1 entries
        gs12 = g2 * s12
        quad1 = (2.0 * v1 + v2) * v2
        v1v1 = v1 * v1
        tau1 = g1 * s1 + gs12 + hs * quad1
        tau2 = gs12 - hs * v1v1
        if self.b1 != 0.0:
            tau1 = tau1 - self.b1 * v1
        if self.b2 != 0.0:
            tau2 = tau2 - self.b2 * v2
        if self.act1 != 0.0:
            tau1 = tau1 + self.act1 * u
        tau2 = tau2 + self.act2 * u
        a1 = i11 * tau1 + i12 * tau2
        a2 = i12 * tau1 + i22 * tau2
        xdot = np.empty(np.broadcast_shapes(x.shape, u.shape + (1,)))
        xdot[..., 0] = v1
        xdot[..., 1] = a1
        xdot[..., 2] = v2
        xdot[..., 3] = a2
        if not jacobians:
            return xdot, None
        c1, c12 = np.cos(q1), np.cos(q12)
        gc12 = g2 * c12
        # r[i, j] = d tau_i / d z_j, z = [q1, v1, q2, v2, u]; the q2 column also carries
        # -(dM/dq2 qddot)_i (dM/dq2 = -hs [[2, 1], [1, 0]]).
        r = np.empty((2, 5) + xdot.shape[:-1])
        r[0, 0] = g1 * c1 + gc12
        r[0, 1] = 2.0 * hs * v2 - self.b1
        r[0, 2] = gc12 + hc * quad1 + hs * (2.0 * a1 + a2)
        r[0, 3] = 2.0 * hs * (v1 + v2)
        r[0, 4] = self.act1
        r[1, 0] = gc12
        r[1, 1] = -2.0 * hs * v1
        r[1, 2] = gc12 - hc * v1v1 + hs * a1
        r[1, 3] = -self.b2
        r[1, 4] = self.act2
        J = np.zeros(xdot.shape + (5,))
        J[..., 0, 1] = 1.0
        J[..., 2, 3] = 1.0
        J[..., 1, :] = np.moveaxis(i11 * r[0] + i12 * r[1], 0, -1)
        J[..., 3, :] = np.moveaxis(i12 * r[0] + i22 * r[1], 0, -1)
        return xdot, J

    def rk4_step(self, x: np.ndarray, u: np.ndarray | float, h: np.ndarray | float) -> np.ndarray:
        """One classical RK4 step of length h with u held over it.

        Args:
            x: (..., 4) public state(s). u: (...) or scalar, N*m. h: (...) or scalar, s.

        Returns:
            (..., 4) the state after h.
        """
        return self.rk4_step_and_jacobians(x, u, h, jacobians=False)[0]

    def rk4_step_and_jacobians(
        self, x: np.ndarray, u: np.ndarray | float, h: np.ndarray | float, *, jacobians: bool = True
    ):
        """One RK4 step with u held over it, and its exact Jacobians (chain rule through the stages).

        k1 = f(x, u), k2 = f(x + h/2 k1, u), k3 = f(x + h/2 k2, u), k4 = f(x + h k3, u),
        x+ = x + h/6 (k1 + 2 k2 + 2 k3 + k4). With D_i = d k_i / d(x, u) (4 x 5) and
        J_i = [df/dx | df/du] at stage i: D_1 = J_1, D_i = J_i [[I + c_i D_{i-1}(:, :4), c_i D_{i-1}(:, 4)],
        [0, 1]] (c = h/2, h/2, h).

        Args:
            x: (..., 4) public state(s). u: (...) or scalar, N*m. h: (...) or scalar, s.
            jacobians: False skips them.

        Returns:
            (x_next (..., 4), G (..., 4, 5)) with G = [dx+/dx | dx+/du].
        """
        x = np.asarray(x, dtype=float)
        batch = x.shape[:-1]
        u = np.asarray(u, dtype=float)
        h = np.asarray(h, dtype=float)
        h_col = h[..., None] if h.ndim else h
        hh = 0.5 * h_col
        # The stage points need only f; their Jacobians are then one batched evaluation.
        k1 = self.f(x, u)
        x2 = x + hh * k1
        k2 = self.f(x2, u)
        x3 = x + hh * k2
        k3 = self.f(x3, u)
        x4 = x + h_col * k3
        k4 = self.f(x4, u)
        x_next = x + (h_col / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)
        if not jacobians:
            return x_next, None
        _, J = self.f_and_jacobians(np.stack([x, x2, x3, x4]), u)
        J1, J2, J3, J4 = J
        # T = [[I + c D(:, :4), c D(:, 4)], [0, 1]]: (..., 5, 5).
        hh3 = hh[..., None] if h.ndim else hh
        h3 = h_col[..., None] if h.ndim else h_col
        eye5 = np.eye(5)
        T = np.broadcast_to(eye5, batch + (5, 5)).copy()
        T[..., :4, :] += hh3 * J1
        D2 = J2 @ T
        T[..., :4, :] = eye5[:4] + hh3 * D2
        D3 = J3 @ T
        T[..., :4, :] = eye5[:4] + h3 * D3
        D4 = J4 @ T
        G = (h3 / 6.0) * (J1 + 2.0 * (D2 + D3) + D4)
        G[..., :, :4] += np.eye(4)
        return x_next, G
