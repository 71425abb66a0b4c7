"""Metrics of one braking run, computed from its recorded trace.

Every metric is a pure function of arrays so that it can be tested against closed forms.
Definitions (repeated in the report):

- ISE ∫(λ − λd)² dt over [0, t_stop], trapezoidal rule on the trace's samples, λ as a ratio;
  ×10⁴ gives %²·s (slip in percent).
- ∫Tb² dt, mean torque ∫Tb dt / t_stop and peak torque max Tb, of the actual brake torque.
- Chattering of a torque signal over a window [t_from, t_to]: the *full* window
  [0.5 s, t_stop], and the *steady* window [1.0 s, t_stop − 0.1 s] that leaves out
  the braking transient (λd settles to within 0.1 % of λc by ln(1000)/10 = 0.69 s; the
  actuator's response to the initial step is down to e^(−1/0.3) = 3.6 % at 1 s for τ = 0.3 s;
  the last 0.1 s holds the last, partial control period and the interpolated 4 km/h crossing).
  The signal is resampled to a uniform grid (step ``GRID_S``, 1 ms: linear interpolation for the
  actual torque, zero-order hold for the commanded torque, which *is* piecewise constant) and its
  least-squares straight line is removed. ``rms_hf_nm``: RMS of the FFT components above
  ``CUTOFF_HZ`` (10 Hz) via Parseval over the rectangular window (kept for continuity: the
  window's end discontinuities leak broadband power above 10 Hz, so a transient counts as
  chattering); ``rms_hf_hann_nm``: the same after a Hann taper, power divided by the taper's
  mean square (3/8), which is the leakage-reduced figure the report uses; ``tv_per_s``: total
  variation Σ|ΔT| of the grid signal divided by the window length; ``reversals_per_s``:
  direction changes whose swing from the previous turning point exceeds ``REVERSAL_NM`` (5 Nm),
  per second; ``mean_nm``: the grid signal's mean (the reference of the chattering threshold).
- Lock fraction: share of [0, t_stop] with λ > 0.9.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from tools.common.records import Record

Array = NDArray[np.float64]

GRID_S = 1e-3
CUTOFF_HZ = 10.0
WINDOW_FROM_S = 0.5
STEADY_FROM_S = 1.0
STEADY_END_MARGIN_S = 0.1
REVERSAL_NM = 5.0
LOCK_SLIP = 0.9
PERCENT_SQ = 1e4
"""ISE with λ as a ratio × 10⁴ = ISE with λ in percent (%²·s)."""


@dataclass(frozen=True)
class Trace:
    """A run recorded on the plant's time base.

    Parameters
    ----------
    t_s
        Sample times [s], strictly increasing, from the start of braking.
    v_m_s, omega_rad_s, torque_nm, distance_m, slip
        Plant state at each sample (torque: the actuator's actual brake torque).
    command_t_s, command_nm
        Times the actuator received a new command and the commanded torque from then on.
    """

    t_s: Array
    v_m_s: Array
    omega_rad_s: Array
    torque_nm: Array
    distance_m: Array
    slip: Array
    command_t_s: Array
    command_nm: Array


def integral(t_s: Array, y: Array) -> float:
    """Trapezoidal ∫y dt on the given samples."""
    if t_s.size < 2:
        return 0.0
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(t_s)))


def ise(t_s: Array, slip: Array, slip_ref: Array) -> float:
    """∫(λ − λd)² dt, λ as a ratio [s]."""
    return integral(t_s, (slip - slip_ref) ** 2)


def lock_fraction(t_s: Array, slip: Array, threshold: float = LOCK_SLIP) -> float:
    """Fraction of the run's duration with λ > ``threshold`` (interval-weighted)."""
    if t_s.size < 2:
        return 0.0
    dt = np.diff(t_s)
    locked = (slip[1:] > threshold) | (slip[:-1] > threshold)
    return float(np.sum(dt[locked]) / (t_s[-1] - t_s[0]))


def resample(t_s: Array, y: Array, t0: float, t1: float, grid_s: float, *, hold: bool) -> Array:
    """``y`` on the uniform grid t0, t0 + grid_s, ... ≤ t1 (linear, or zero-order hold)."""
    n = int(np.floor((t1 - t0) / grid_s + 1e-9)) + 1
    grid = t0 + grid_s * np.arange(max(n, 0))
    if hold:
        idx = np.searchsorted(t_s, grid, side="right") - 1
        return np.asarray(y[np.clip(idx, 0, y.size - 1)], dtype=np.float64)
    return np.asarray(np.interp(grid, t_s, y), dtype=np.float64)


def rms_above(
    y: Array, grid_s: float, cutoff_hz: float = CUTOFF_HZ, *, hann: bool = False
) -> float:
    """RMS of the components of ``y`` above ``cutoff_hz`` after removing its straight line.

    Parseval on the real FFT: RMS² = (|X0|² + 2Σ|Xk|² (+|X_N/2|²)) / N²; only bins with
    f > cutoff contribute. With ``hann`` the detrended signal is multiplied by a Hann window
    first and the power divided by the window's mean square (≈ 3/8), so a stationary sine keeps
    its RMS while the leakage of the window's ends (sidelobes falling as 1/f³ instead of 1/f)
    no longer puts a slow component above the cutoff.
    """
    n = y.size
    if n < 4:
        return 0.0
    x = np.arange(n, dtype=np.float64)
    slope, offset = np.polyfit(x, y, 1)
    detrended = y - (slope * x + offset)
    norm = 1.0
    if hann:
        taper = np.hanning(n)
        detrended = detrended * taper
        norm = float(np.mean(taper**2))
    spectrum = np.fft.rfft(detrended)
    freqs = np.fft.rfftfreq(n, grid_s)
    weight = np.full(freqs.size, 2.0)
    weight[0] = 1.0
    if n % 2 == 0:
        weight[-1] = 1.0
    keep = freqs > cutoff_hz
    power = float(np.sum(weight[keep] * np.abs(spectrum[keep]) ** 2)) / (n * n * norm)
    return float(np.sqrt(power))


def total_variation(y: Array) -> float:
    """Σ|y[k+1] − y[k]|."""
    return float(np.sum(np.abs(np.diff(y)))) if y.size > 1 else 0.0


def reversals(y: Array, threshold: float = REVERSAL_NM) -> int:
    """Direction changes of ``y`` whose swing from the last turning point exceeds ``threshold``.

    Hysteresis turning-point count: a reversal is counted when the signal has moved more than
    ``threshold`` back from the running extremum. A sine of amplitude A > threshold/2 gives two
    per period; smaller wiggles give none.
    """
    if y.size < 2:
        return 0
    count = 0
    direction = 0  # +1 rising, -1 falling, 0 undecided
    extreme = float(y[0])
    start = float(y[0])
    for value in y[1:]:
        v = float(value)
        if direction == 0:
            if v - start > threshold:
                direction, extreme = 1, v
            elif start - v > threshold:
                direction, extreme = -1, v
        elif direction > 0:
            if v > extreme:
                extreme = v
            elif extreme - v > threshold:
                count += 1
                direction, extreme = -1, v
        else:
            if v < extreme:
                extreme = v
            elif v - extreme > threshold:
                count += 1
                direction, extreme = 1, v
    return count


@dataclass(frozen=True, slots=True)
class Chattering(Record):
    """Chattering measures of one torque signal over one window (:func:`chattering`)."""

    #: RMS of the detrended signal's FFT components above 10 Hz, rectangular window
    #: (Parseval; kept for continuity: the window's ends leak a transient above 10 Hz) [Nm]
    rms_hf_nm: float
    #: the same after a Hann taper, power divided by the taper's mean square (3/8): the
    #: leakage-reduced figure the report uses [Nm]
    rms_hf_hann_nm: float
    tv_per_s: float  #: total variation Σ|ΔT| of the 1 ms grid signal ÷ the window length [Nm/s]
    #: direction changes whose swing from the last turning point exceeds 5 Nm, ÷ the
    #: window length [1/s]
    reversals_per_s: float
    window_s: float  #: window length t_to_s − t_from_s (0 when shorter than 10 ms) [s]
    mean_nm: float  #: mean of the grid signal: the chattering threshold's reference [Nm]
    t_from_s: float  #: start of the window, from the start of braking [s]
    t_to_s: float  #: end of the window [s]


@dataclass(frozen=True, slots=True)
class ChatteringPair(Record):
    """The chattering of the actual and of the commanded brake torque over one window."""

    torque: Chattering  #: the actuator's actual torque Tb (linear interpolation on the grid)
    #: the commanded torque kb·Pb, clipped to the actuator's maximum (zero-order hold)
    command: Chattering


@dataclass(frozen=True, slots=True)
class RunMetrics(Record):
    """The metrics of one stop computed from its trace (:func:`run_metrics`)."""

    stopping_distance_m: float  #: distance from t = 0 to the 4 km/h crossing [m]
    stopping_time_s: float  #: time t_stop from the brake applied to 4 km/h [s]
    ise: float  #: ISE ∫(λ − λd)² dt over [0, t_stop], trapezoidal, λ a ratio [s]
    ise_pct2_s: float  #: the ISE with λ in percent: ise × 10⁴ [%²·s]
    integral_torque_sq: float  #: ∫Tb² dt of the actual torque [N²m²s]
    torque_impulse_nm_s: float  #: ∫Tb dt [Nm·s]
    mean_torque_nm: float  #: ∫Tb dt / t_stop [Nm]
    peak_torque_nm: float  #: max Tb [Nm]
    peak_torque_t_s: float  #: time of the peak torque [s]
    peak_command_nm: float  #: largest commanded torque kb·Pb (0 without commands) [Nm]
    lock_fraction: float  #: share of [0, t_stop] with λ > 0.9 (interval-weighted) [-]
    chattering: ChatteringPair  #: chattering over the full window [0.5 s, t_stop]
    #: chattering over the steady window [1.0 s, t_stop − 0.1 s] (without the transient)
    chattering_steady: ChatteringPair


def chattering(
    t_s: Array,
    y: Array,
    t_stop: float,
    *,
    hold: bool,
    t_from: float = WINDOW_FROM_S,
) -> Chattering:
    """The chattering measures of ``y`` over [t_from, t_stop] (see the module docstring).

    ``t_stop`` is the window's end (the stop, or t_stop − margin for the steady window).
    Returns zeros (and ``window_s`` 0) when the window is shorter than 10 grid steps.
    """
    window = t_stop - t_from
    if window < 10 * GRID_S or t_s.size < 2:
        return Chattering(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, t_from_s=t_from, t_to_s=t_stop)
    g = resample(t_s, y, t_from, t_stop, GRID_S, hold=hold)
    return Chattering(
        rms_hf_nm=rms_above(g, GRID_S, CUTOFF_HZ),
        rms_hf_hann_nm=rms_above(g, GRID_S, CUTOFF_HZ, hann=True),
        tv_per_s=total_variation(g) / window,
        reversals_per_s=reversals(g, REVERSAL_NM) / window,
        window_s=window,
        mean_nm=float(np.mean(g)),
        t_from_s=t_from,
        t_to_s=t_stop,
    )


def run_metrics(trace: Trace, slip_ref: Array) -> RunMetrics:
    """All trace metrics of one run (their results.json fields: :class:`RunMetrics`).

    Parameters
    ----------
    trace
        The run; it ends at the stop (4 km/h) or at the time limit.
    slip_ref
        λd at each of ``trace.t_s``.
    """
    t = trace.t_s
    t_stop = float(t[-1] - t[0])
    torque = trace.torque_nm
    steady_end = t_stop - STEADY_END_MARGIN_S
    e = ise(t, trace.slip, slip_ref)
    impulse = integral(t, torque)
    return RunMetrics(
        stopping_distance_m=float(trace.distance_m[-1] - trace.distance_m[0]),
        stopping_time_s=t_stop,
        ise=e,
        ise_pct2_s=e * PERCENT_SQ,
        integral_torque_sq=integral(t, torque**2),
        torque_impulse_nm_s=impulse,
        mean_torque_nm=impulse / t_stop if t_stop > 0 else 0.0,
        peak_torque_nm=float(np.max(torque)),
        peak_torque_t_s=float(t[int(np.argmax(torque))] - t[0]),
        peak_command_nm=float(np.max(trace.command_nm)) if trace.command_nm.size else 0.0,
        lock_fraction=lock_fraction(t, trace.slip),
        chattering=ChatteringPair(
            torque=chattering(t, torque, t_stop, hold=False),
            command=chattering(trace.command_t_s, trace.command_nm, t_stop, hold=True),
        ),
        chattering_steady=ChatteringPair(
            torque=chattering(t, torque, steady_end, hold=False, t_from=STEADY_FROM_S),
            command=chattering(
                trace.command_t_s, trace.command_nm, steady_end, hold=True, t_from=STEADY_FROM_S
            ),
        ),
    )
