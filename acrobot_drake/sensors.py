"""Joint-angle encoders: sampled, quantised, noisy, optionally one sample late.

A reading of the public state x = [q1, q1dot, q2, q2dot] (rad, rad/s) at t_k is::

    y_k = wrap(delta * round((q + n_k) / delta)),  q = [q1, q2],  n_k ~ N(0, noise_std^2 I)

with delta = 2 pi / counts_per_revolution (no rounding when that is 0) and the
angles wrapped to [-pi, pi]. Velocities are not measured. n_k is the k-th draw of
a numpy Generator seeded from the scenario: draws are indexed by the sample
number k = round(t_k / dt), so the noise does not depend on how often Drake
evaluates the port.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from acrobot_drake.state import ANGLE_INDICES

_BLOCK = 1024  # noise samples drawn at a time


class _NoiseSequence:
    """n_0, n_1, ... (each (2,), rad) drawn in order from one Generator, kept."""

    def __init__(self, *, rng: np.random.Generator, std: float):
        self._rng = rng
        self._std = float(std)
        self._draws = np.zeros((0, 2))

    def __getitem__(self, k: int) -> np.ndarray:
        while k >= self._draws.shape[0]:
            block = self._std * self._rng.standard_normal((_BLOCK, 2))
            self._draws = np.vstack([self._draws, block])
        return self._draws[k]


def quantise(angles: np.ndarray, counts_per_revolution: int) -> np.ndarray:
    """Rounds angles (rad) to the nearest encoder count; 0 counts = no rounding."""
    angles = np.asarray(angles, dtype=float)
    if counts_per_revolution == 0:
        return angles.copy()
    delta = 2.0 * np.pi / counts_per_revolution
    return delta * np.round(angles / delta)


class AngleEncoders(LeafSystem):
    """Two joint encoders reading q1 and q2 once per period dt.

    Ports:
        input ``x`` (4): the true public state, angles wrapped, rad and rad/s.
        output ``y`` (2): the reading available at t_k, [q1, q2], rad. With
            ``delay_steps = 0`` it is the reading of t_k (direct feedthrough
            from ``x``, noise n_k); with 1 it is the reading of t_{k-1}, held as
            discrete state (0 before the first sample).
    """

    def __init__(
        self,
        *,
        dt: float,
        counts_per_revolution: int,
        noise_std: float,
        delay_steps: int,
        rng: np.random.Generator,
    ):
        """
        Args:
            dt: sample period, s.
            counts_per_revolution: counts per 2 pi rad, or 0 for none.
            noise_std: additive noise standard deviation, rad.
            delay_steps: 0 or 1.
            rng: the Generator the noise is drawn from (seeded by the scenario).
        """
        super().__init__()
        if delay_steps not in (0, 1):
            raise ValueError(f"delay_steps must be 0 or 1, got {delay_steps!r}")
        self._dt = float(dt)
        self._counts = int(counts_per_revolution)
        self._noise = _NoiseSequence(rng=rng, std=noise_std)
        self._x = self.DeclareVectorInputPort("x", 4)
        if delay_steps == 0:
            self.DeclareVectorOutputPort("y", 2, self._calc_now)
        else:
            self._held = self.DeclareDiscreteState(2)
            self.DeclareStateOutputPort("y", self._held)
            self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._sample)

    def read(self, x: np.ndarray, k: int) -> np.ndarray:
        """The reading (2,) of public state x at sample k, rad."""
        q = np.asarray(x, dtype=float)[list(ANGLE_INDICES)]
        y = quantise(q + self._noise[k], self._counts)
        return y - 2.0 * np.pi * np.round(y / (2.0 * np.pi))  # wrapped to [-pi, pi]

    def _index(self, context) -> int:
        return int(round(context.get_time() / self._dt))

    def _calc_now(self, context, output: BasicVector) -> None:
        output.SetFromVector(self.read(self._x.Eval(context), self._index(context)))

    def _sample(self, context, discrete_state) -> None:
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            self.read(self._x.Eval(context), self._index(context))
        )
