"""Metrics against closed forms."""

from __future__ import annotations

import numpy as np
import pytest

from tools.common import metrics


def test_rms_above_cutoff_of_a_sinusoid_on_a_ramp() -> None:
    t = np.arange(0.0, 2.0, 1e-3)
    y = 500.0 + 100.0 * t + 8.0 * np.sin(2 * np.pi * 50.0 * t)
    assert metrics.rms_above(y, 1e-3, 10.0) == pytest.approx(8.0 / np.sqrt(2), rel=1e-3)


def test_rms_above_ignores_slow_components() -> None:
    t = np.arange(0.0, 2.0, 1e-3)
    y = 20.0 * np.sin(2 * np.pi * 2.0 * t)
    # Only the leakage of the straight-line removal over a rectangular window remains (< 5 %).
    assert metrics.rms_above(y, 1e-3, 10.0) < 0.05 * 20.0 / np.sqrt(2)


def test_total_variation_and_reversals_of_a_sine() -> None:
    t = np.arange(0.0, 1.0 + 1e-9, 1e-3)
    y = 10.0 * np.sin(2 * np.pi * 5.0 * t)
    assert metrics.total_variation(y) == pytest.approx(4 * 10.0 * 5, rel=1e-3)
    assert metrics.reversals(y, 5.0) == 10  # 5 peaks and 5 troughs, each confirmed
    assert metrics.reversals(0.2 * y, 5.0) == 0


def test_ise_of_a_constant_error_and_integral() -> None:
    t = np.linspace(0.0, 3.0, 301)
    slip = np.full_like(t, 0.2)
    ref = np.full_like(t, 0.18)
    assert metrics.ise(t, slip, ref) == pytest.approx(0.02**2 * 3.0)
    assert metrics.integral(t, t) == pytest.approx(4.5)


def test_lock_fraction() -> None:
    t = np.linspace(0.0, 1.0, 1001)
    slip = np.where(t >= 0.75, 1.0, 0.1)
    assert metrics.lock_fraction(t, slip) == pytest.approx(0.25, abs=2e-3)


def test_chattering_window_and_hold_resampling() -> None:
    t = np.arange(0.0, 3.0, 1e-3)
    y = 100.0 + 6.0 * np.sin(2 * np.pi * 40.0 * t)
    c = metrics.chattering(t, y, 2.5, hold=False)
    assert c.window_s == pytest.approx(2.0)
    assert c.rms_hf_nm == pytest.approx(6.0 / np.sqrt(2), rel=1e-2)
    assert c.reversals_per_s == pytest.approx(80.0, rel=0.02)
    steps = metrics.resample(np.array([0.0, 1.0]), np.array([1.0, 2.0]), 0.0, 2.0, 0.5, hold=True)
    assert list(steps) == [1.0, 1.0, 2.0, 2.0, 2.0]


def test_hann_rms_above_of_a_pure_20hz_sine() -> None:
    # Closed form: a stationary sine's RMS is A/√2; the Hann taper's power loss is undone by
    # dividing by mean(h²), so within 1 % (2 s window, 40 cycles).
    t = np.arange(0.0, 2.0, 1e-3)
    y = 7.0 * np.sin(2 * np.pi * 20.0 * t + 0.3)
    assert metrics.rms_above(y, 1e-3, 10.0, hann=True) == pytest.approx(7.0 / np.sqrt(2), rel=1e-2)


def test_hann_rms_above_of_a_2hz_sine_is_near_zero() -> None:
    # 2 Hz is 8 bins below the cutoff; Hann sidelobes (1/f³) leave < 0.1 % of A/√2, while the
    # rectangular window leaks more than ten times as much.
    t = np.arange(0.0, 2.0, 1e-3)
    y = 20.0 * np.sin(2 * np.pi * 2.0 * t + 0.7)
    hann = metrics.rms_above(y, 1e-3, 10.0, hann=True)
    assert hann < 1e-3 * 20.0 / np.sqrt(2)
    assert metrics.rms_above(y, 1e-3, 10.0) > 10 * hann


def test_steady_window_in_run_metrics() -> None:
    t = np.arange(0.0, 3.0 + 1e-9, 1e-3)
    torque = 1000.0 + np.where(t < 0.8, 200.0 * np.sin(2 * np.pi * 30.0 * t), 0.0)
    zero = np.zeros_like(t)
    trace = metrics.Trace(t, zero + 10.0, zero + 30.0, torque, t, zero + 0.18, t, torque)
    m = metrics.run_metrics(trace, zero + 0.18)
    steady, full = m.chattering_steady.torque, m.chattering.torque
    assert steady.t_from_s == metrics.STEADY_FROM_S
    assert steady.t_to_s == pytest.approx(3.0 - metrics.STEADY_END_MARGIN_S)
    assert steady.rms_hf_hann_nm < 1e-9  # the burst ends before 1.0 s
    assert full.rms_hf_hann_nm > 1.0
    assert steady.mean_nm == pytest.approx(1000.0)
