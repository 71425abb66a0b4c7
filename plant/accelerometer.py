"""Longitudinal accelerometer: bias, white noise, quantisation, saturation, its own sample period.

The ECU's reference-speed estimator integrates this signal while the wheel cannot be trusted,
so its bias is what matters: a bias ``b`` integrated over an extrapolation interval ``T`` is a
speed error ``b·T``. The bias stands for the sensor's offset and for what a body-fixed
accelerometer cannot separate from deceleration on a level road: road grade (``g·sin θ``, a 2 %
grade is 0.2 m/s²) and body pitch under braking. Figures are typical of the low-g MEMS
sensors of ESP sensor clusters (range about ±2 g, offset some tens of mg including mounting);
they are not a particular part's data sheet.

The sensor samples the true vehicle acceleration dv/dt (negative while braking) at
``t0 + phase_s + k·sample_period_s``; between samples its output holds the latest one.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from plant.errors import (
    InputError,
    ParameterError,
    finite_input,
    require_finite,
    require_non_negative,
    require_positive,
)


@dataclass(frozen=True, slots=True)
class AccelerometerParams:
    """A longitudinal accelerometer.

    Parameters
    ----------
    sample_period_s : float
        Sample period [s] (10 ms: the rate of a typical CAN sensor-cluster message).
    phase_s : float
        First sample time after the start [s], in ``[0, sample_period_s)``.
    bias_m_s2 : float
        Constant offset added to every sample [m/s²] (typical 0.1, about 10 mg).
    noise_std_m_s2 : float
        Standard deviation of the white noise of one sample [m/s²] (typical 0.05).
    resolution_m_s2 : float or None
        Output quantum [m/s²] (None: unquantised; pass the DBC signal's scale once the
        accelerometer has its message).
    range_m_s2 : float
        Saturation of the output to ``±range_m_s2`` [m/s²] (typical ±2 g).
    seed : int
        Seed of the noise sequence (one sequence per sensor, sample by sample).
    """

    sample_period_s: float = 0.01
    phase_s: float = 0.0
    bias_m_s2: float = 0.1
    noise_std_m_s2: float = 0.05
    resolution_m_s2: float | None = None
    range_m_s2: float = 2.0 * 9.81
    seed: int = 0

    def __post_init__(self) -> None:
        require_positive("sample_period_s", self.sample_period_s)
        require_non_negative("phase_s", self.phase_s)
        if self.phase_s >= self.sample_period_s:
            raise ParameterError(
                f"phase_s must be < sample_period_s, got {self.phase_s!r} >= "
                f"{self.sample_period_s!r}"
            )
        require_finite("bias_m_s2", self.bias_m_s2)
        require_non_negative("noise_std_m_s2", self.noise_std_m_s2)
        if self.resolution_m_s2 is not None:
            require_positive("resolution_m_s2", self.resolution_m_s2)
        require_positive("range_m_s2", self.range_m_s2)

    def output_m_s2(self, true_accel_m_s2: float, noise: float) -> float:
        """One sample: (true + bias + σ·noise), quantised, saturated [m/s²].

        Parameters
        ----------
        true_accel_m_s2 : float
            The vehicle's true acceleration at the sample instant [m/s²].
        noise : float
            A standard-normal draw.
        """
        value = true_accel_m_s2 + self.bias_m_s2 + self.noise_std_m_s2 * noise
        quantum = self.resolution_m_s2
        if quantum is not None:
            value = round(value / quantum) * quantum
        return min(max(value, -self.range_m_s2), self.range_m_s2)


@dataclass(frozen=True, slots=True)
class AccelReading:
    """The latest sample: value [m/s²], its time [s] and its index (0 for the first)."""

    accel_m_s2: float
    t_s: float
    index: int


class Accelerometer:
    """Samples the true acceleration the plant feeds it at every integration step.

    Parameters
    ----------
    params : AccelerometerParams
        The sensor.
    t0_s : float
        Start time [s].
    accel0_m_s2 : float
        True acceleration at the start [m/s²].
    """

    def __init__(self, params: AccelerometerParams, t0_s: float = 0.0, accel0_m_s2: float = 0.0):
        self.params = params
        self._rng = np.random.default_rng(params.seed)
        self._t0 = finite_input("t0_s", t0_s)
        self._t = self._t0
        self._accel = finite_input("accel0_m_s2", accel0_m_s2)
        self._next_index = 0
        self._latest: AccelReading | None = None
        if params.phase_s == 0.0:
            self._take(self._accel)

    def _sample_time_s(self, index: int) -> float:
        return self._t0 + self.params.phase_s + index * self.params.sample_period_s

    def _take(self, true_accel_m_s2: float) -> None:
        index = self._next_index
        noise = float(self._rng.standard_normal())
        value = self.params.output_m_s2(true_accel_m_s2, noise)
        self._latest = AccelReading(value, self._sample_time_s(index), index)
        self._next_index = index + 1

    def update(self, t_s: float, accel_m_s2: float) -> None:
        """Advance to ``t_s`` with the true acceleration ``accel_m_s2`` there.

        Every sample instant in the step is taken on the straight line between the previous
        update and this one.

        Raises
        ------
        InputError
            If the time runs backwards or a value is not finite.
        """
        t1, a1 = finite_input("t_s", t_s), finite_input("accel_m_s2", accel_m_s2)
        t0, a0 = self._t, self._accel
        if t1 < t0:
            raise InputError(f"t_s must not run backwards: {t1!r} after {t0!r}")
        while (t_k := self._sample_time_s(self._next_index)) <= t1:
            weight = (t_k - t0) / (t1 - t0) if t1 > t0 else 1.0
            self._take(a0 + weight * (a1 - a0))
        self._t, self._accel = t1, a1

    def reading(self) -> AccelReading | None:
        """The latest sample (held between samples); None before the first."""
        return self._latest
