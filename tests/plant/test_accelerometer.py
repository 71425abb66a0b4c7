"""Accelerometer: exact samples of a linear trajectory, bias and noise statistics, quantum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from plant.accelerometer import Accelerometer, AccelerometerParams
from plant.errors import InputError, ParameterError

CLEAN = AccelerometerParams(bias_m_s2=0.0, noise_std_m_s2=0.0)


def _samples(sensor: Accelerometer, accel: object, t_end_s: float, step_s: float) -> list:
    out = {}
    if (first := sensor.reading()) is not None:
        out[first.index] = first
    for k in range(1, round(t_end_s / step_s) + 1):
        t = k * step_s
        sensor.update(t, accel(t))  # type: ignore[operator]
        if (r := sensor.reading()) is not None:
            out[r.index] = r
    return [out[i] for i in sorted(out)]


@pytest.mark.parametrize("step_s", [2e-3, 0.7e-3, 10e-3])
def test_samples_a_linear_trajectory_exactly_at_its_own_period(step_s: float) -> None:
    params = AccelerometerParams(bias_m_s2=0.0, noise_std_m_s2=0.0, phase_s=0.003)
    sensor = Accelerometer(params, accel0_m_s2=-1.0)

    def accel(t: float) -> float:
        return -1.0 - 20.0 * t

    samples = _samples(sensor, accel, 0.5, step_s)
    # Samples at 3 ms + k·10 ms, whatever the integration step.
    assert [s.index for s in samples] == list(range(len(samples)))
    assert len(samples) == math.floor((0.5 - 0.003) / 0.01) + 1
    for s in samples:
        assert s.t_s == pytest.approx(0.003 + 0.01 * s.index, abs=1e-12)
        assert s.accel_m_s2 == pytest.approx(accel(s.t_s), abs=1e-12)


def test_output_holds_between_samples() -> None:
    sensor = Accelerometer(CLEAN, accel0_m_s2=2.0)
    first = sensor.reading()
    assert first is not None and first.accel_m_s2 == 2.0 and first.t_s == 0.0  # phase 0
    sensor.update(0.004, 5.0)
    assert sensor.reading() == first


def test_bias_and_noise_have_their_stated_statistics() -> None:
    params = AccelerometerParams(bias_m_s2=0.1, noise_std_m_s2=0.05, seed=11)
    sensor = Accelerometer(params, accel0_m_s2=-6.0)
    values = np.array([s.accel_m_s2 for s in _samples(sensor, lambda t: -6.0, 40.0, 0.01)])
    n = values.size
    assert n == 4001
    # Mean within 4 standard errors of true + bias; std within 4 standard errors of σ.
    assert abs(values.mean() - (-6.0 + 0.1)) < 4.0 * 0.05 / math.sqrt(n)
    assert abs(values.std(ddof=1) - 0.05) < 4.0 * 0.05 / math.sqrt(2.0 * (n - 1))


def test_noise_is_seeded() -> None:
    def run(seed: int) -> list[float]:
        sensor = Accelerometer(AccelerometerParams(seed=seed))
        return [s.accel_m_s2 for s in _samples(sensor, lambda t: 0.0, 0.2, 1e-3)]

    assert run(5) == run(5)
    assert run(5) != run(6)


def test_quantisation_and_saturation() -> None:
    params = AccelerometerParams(bias_m_s2=0.0, noise_std_m_s2=0.0, resolution_m_s2=0.02)
    assert params.output_m_s2(-3.333, 0.0) == pytest.approx(-3.34)
    assert params.output_m_s2(0.011, 0.0) == pytest.approx(0.02)
    assert params.output_m_s2(-50.0, 0.0) == -params.range_m_s2
    assert params.output_m_s2(50.0, 0.0) == params.range_m_s2
    noisy = AccelerometerParams(bias_m_s2=0.5, noise_std_m_s2=0.1)
    assert noisy.output_m_s2(1.0, -2.0) == pytest.approx(1.0 + 0.5 - 0.2)


def test_bad_inputs_raise() -> None:
    sensor = Accelerometer(CLEAN, t0_s=1.0)
    with pytest.raises(InputError):
        sensor.update(0.9, 0.0)
    with pytest.raises(InputError):
        sensor.update(1.1, math.inf)
    for bad in (
        {"sample_period_s": 0.0},
        {"phase_s": 0.01},
        {"noise_std_m_s2": -1.0},
        {"bias_m_s2": math.nan},
        {"resolution_m_s2": 0.0},
    ):
        with pytest.raises(ParameterError):
            AccelerometerParams(**bad)  # type: ignore[arg-type]
