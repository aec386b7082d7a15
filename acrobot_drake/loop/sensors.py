"""Joint-angle encoders: sampled, quantised, noisy, optionally one sample late.

A reading of the public state x = [q1, q1dot, q2, q2dot] (rad, rad/s) at t_k is::

    y_k = wrap(delta * round((q + n_k) / delta)),  q = [q1, q2],  n_k ~ N(0, noise_std^2 I)

with delta = 2 pi / counts_per_revolution (no rounding when that is 0) and the
angles wrapped to [-pi, pi]. Velocities are not measured. n_k is the k-th draw of
a numpy Generator seeded from the scenario (:func:`noise_samples`), drawn
before the run and held as a numeric parameter of the system's Context (a
sweep can set another seed's draws in a fresh Context without rebuilding);
the reading at t_k uses sample k = round(t_k / dt), so the noise does not
depend on how often Drake evaluates the port.
"""

import dataclasses

import numpy as np
from pydrake.systems.framework import BasicVector, LeafSystem

from acrobot_drake.state import ANGLE_INDICES

_BLOCK = 1024  # noise samples drawn at a time


def noise_samples(*, seed: int, std: float, count: int) -> np.ndarray:
    """n_0 .. n_{count-1} (count, 2), rad: the encoders' noise, drawn in order
    from ``numpy.random.default_rng(seed)`` in blocks of 1024 samples (the
    draws are a function of the seed and the sample number only)."""
    rng = np.random.default_rng(seed)
    blocks = [std * rng.standard_normal((_BLOCK, 2)) for _ in range(-(-count // _BLOCK))]
    return np.vstack(blocks)[:count] if blocks else np.zeros((0, 2))


@dataclasses.dataclass
class SensorConfig:
    """The joint-angle encoders (used only when ``estimator.enabled``).

    Only q1 and q2 are measured, once per control period at t_k; velocities are
    not. A reading is ``wrap(delta * round((q + n) / delta))`` with n ~ N(0,
    noise_std^2) drawn from the scenario's seed and delta = 2 pi /
    counts_per_revolution (no quantisation if 0).

    Attributes:
        counts_per_revolution: encoder resolution, counts per 2 pi rad; 0 for
            an unquantised reading.
        noise_std: standard deviation of the additive Gaussian noise, rad.
        delay_steps: 0 (the estimator at t_k gets the angles of t_k) or 1 (it
            gets those of t_{k-1}; before the first sample the reading is 0).
    """

    counts_per_revolution: int = 0
    noise_std: float = 0.0
    delay_steps: int = 0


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
        noise: np.ndarray,
    ):
        """
        Args:
            dt: sample period, s.
            counts_per_revolution: counts per 2 pi rad, or 0 for none.
            noise_std: additive noise standard deviation, rad.
            delay_steps: 0 or 1.
            noise: (K, 2) the noise n_k of every sample the run reads, rad
                (:func:`noise_samples`); a reading past sample K - 1 is an error.
        """
        super().__init__()
        if delay_steps not in (0, 1):
            raise ValueError(f"delay_steps must be 0 or 1, got {delay_steps!r}")
        self._dt = float(dt)
        self._counts = int(counts_per_revolution)
        noise = np.asarray(noise, dtype=float)
        if noise.ndim != 2 or noise.shape[1] != 2:
            raise ValueError(f"noise must have shape (K, 2), got {noise.shape}")
        self._samples = noise.shape[0]
        self._noise_index = self.DeclareNumericParameter(BasicVector(noise.ravel()))
        self._x = self.DeclareVectorInputPort("x", 4)
        if delay_steps == 0:
            self.DeclareVectorOutputPort("y", 2, self._calc_now)
        else:
            self._held = self.DeclareDiscreteState(2)
            self.DeclareStateOutputPort("y", self._held)
            self.DeclarePeriodicDiscreteUpdateEvent(period_sec=self._dt, offset_sec=0.0, update=self._sample)

    def set_noise(self, context, noise: np.ndarray) -> None:
        """Gives this system's ``context`` (its own) another run's noise, (K, 2) rad, K as built."""
        noise = np.asarray(noise, dtype=float)
        if noise.shape != (self._samples, 2):
            raise ValueError(f"noise must have shape ({self._samples}, 2), got {noise.shape}")
        context.get_mutable_numeric_parameter(self._noise_index).SetFromVector(noise.ravel())

    def read(self, context, x: np.ndarray, k: int) -> np.ndarray:
        """The reading (2,) of public state x at sample k, rad, with the noise of ``context``."""
        if not 0 <= k < self._samples:
            raise RuntimeError(f"encoder sample {k} read, but noise was drawn for samples 0..{self._samples - 1}")
        noise = context.get_numeric_parameter(self._noise_index).value()
        q = np.asarray(x, dtype=float)[list(ANGLE_INDICES)]
        y = quantise(q + noise[2 * k : 2 * k + 2], self._counts)
        return y - 2.0 * np.pi * np.round(y / (2.0 * np.pi))  # wrapped to [-pi, pi]

    def _index(self, context) -> int:
        return int(round(context.get_time() / self._dt))

    def _calc_now(self, context, output: BasicVector) -> None:
        output.SetFromVector(self.read(context, self._x.Eval(context), self._index(context)))

    def _sample(self, context, discrete_state) -> None:
        discrete_state.get_mutable_vector(self._held).SetFromVector(
            self.read(context, self._x.Eval(context), self._index(context))
        )
