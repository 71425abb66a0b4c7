"""Tone-wheel wheel-speed sensor and the ABS sensor interface's edge-timing speed computation.

A toothed ring (the tone wheel) turns with the wheel; an active (Hall or magnetoresistive)
sensor gives one edge per tooth and the ECU's input-capture timer stamps the edges. The
signal frequency is proportional to the wheel speed (Bosch, *Automotive Handbook*, wheel-speed
sensors); the ECU turns the edge stamps into a speed.

Speed computation (the M/T method of Ohmae et al., "A microprocessor-controlled high-accuracy
wide-range speed regulator for motor drives", IEEE Trans. Ind. Electron. IE-29(3), 1982): at
each sample the ECU counts the edges ``n`` since the reference edge (the last edge of the
previous sample) and divides the nominal angle they span by the time between the reference
edge and the newest edge::

    ω = n · (2π / teeth) / (t_last_edge − t_reference_edge)

The windows are contiguous (each starts at the edge that ended the previous one), so over any
run of samples the measured angle telescopes to the true one: pitch errors average out exactly
over a revolution and the measurement is the mean ω between the two edges (for a linear ω(t)
that is ω at the window's midpoint time).

Low-speed starvation: when no edge arrived since the previous sample, the reading holds the
last measured value, capped by ``pitch / (t − t_last_edge)`` (the missing edge proves the wheel
turned less than about one pitch since the last one, so a locking wheel's reading falls instead
of freezing); ``standstill_timeout_s`` after the last edge it reads 0.0. A reading of 0 is a
valid measurement (a locked wheel is what ABS must see); the reading is invalid only before the
first measurement (fewer than two edges seen).

Feeding the sensor: the plant calls :meth:`ToneWheelSensor.update` with ``(t, ω)`` at the end of
every integration step. The sensor integrates the angle with the trapezoid rule (ω linear over
the step) and places each tooth crossing exactly on that quadratic θ(t). The error is the
trapezoid rule's: an angle error per step of at most ``h³/12 · max|ω''|`` (h the step), so an
edge-time error of that over ω; at h = 2 ms and a violent ``ω'' = 1e5 rad/s³`` that is 7e-5 rad
against a 0.13 rad pitch (48 teeth). For a linear ω(t) (constant ω or constant angular
deceleration) the edges are exact.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from plant.errors import (
    InputError,
    ParameterError,
    finite_input,
    non_negative_input,
    require_non_negative,
    require_positive,
)

# An edge may move by at most this fraction of a pitch, so the edges stay in tooth order.
_MAX_PITCH_ERROR = 0.25


@dataclass(frozen=True, slots=True)
class ToneWheelParams:
    """A tone wheel, its sensor and the ECU's edge capture.

    Parameters
    ----------
    teeth : int
        Teeth on the ring (typical passenger-car rings have some 40 to 50; 48 here).
    pitch_error_std : float
        Standard deviation of each edge's angular position error, as a fraction of the nominal
        pitch (typical ring run-out and tooth tolerances: a few tenths of a percent; 0 is an
        ideal ring). Drawn once per wheel from ``seed`` and clipped to ±0.25.
    seed : int
        Seed of the ring's pitch errors (one fixed ring per wheel).
    capture_resolution_s : float
        Input-capture timer resolution [s]; edge stamps are floored to it (typical 1 µs;
        0 stamps exactly).
    standstill_timeout_s : float
        Time without an edge after which the reading is 0.0 [s] (0.1 s: 1.3 rad/s at 48 teeth).
    resolution_rad_s : float or None
        Output quantum [rad/s]; pass the DBC ``WheelSpeed`` signal's scale to report what the
        wire carries. None: unquantised (the codec quantises when encoding).
    """

    teeth: int = 48
    pitch_error_std: float = 0.002
    seed: int = 0
    capture_resolution_s: float = 1e-6
    standstill_timeout_s: float = 0.1
    resolution_rad_s: float | None = None

    def __post_init__(self) -> None:
        if isinstance(self.teeth, bool) or not isinstance(self.teeth, int) or self.teeth < 2:
            raise ParameterError(f"teeth must be an integer >= 2, got {self.teeth!r}")
        require_non_negative("pitch_error_std", self.pitch_error_std)
        require_non_negative("capture_resolution_s", self.capture_resolution_s)
        require_positive("standstill_timeout_s", self.standstill_timeout_s)
        if self.resolution_rad_s is not None:
            require_positive("resolution_rad_s", self.resolution_rad_s)

    @property
    def pitch_rad(self) -> float:
        """Nominal angular pitch 2π/teeth [rad]."""
        return 2.0 * math.pi / self.teeth

    def edge_offsets(self) -> tuple[float, ...]:
        """The ring's per-edge position errors, as fractions of the pitch (fixed by ``seed``)."""
        if self.pitch_error_std == 0.0:
            return (0.0,) * self.teeth
        draws = np.random.default_rng(self.seed).standard_normal(self.teeth)
        clipped = np.clip(draws * self.pitch_error_std, -_MAX_PITCH_ERROR, _MAX_PITCH_ERROR)
        return tuple(float(x) for x in clipped)


@dataclass(frozen=True, slots=True)
class WheelSpeedReading:
    """One sample of the sensor interface.

    Parameters
    ----------
    speed_rad_s : float
        Measured wheel speed [rad/s] (quantised if the params say so).
    valid : bool
        False only before the first measurement (fewer than two edges seen).
    edges : int
        Edges counted in this sample's window (0: starved, the reading is held or 0).
    """

    speed_rad_s: float
    valid: bool
    edges: int


class ToneWheelSensor:
    """Edge timestamps from the integrated wheel angle, speed by the M/T method.

    Edge ``j`` (counted from 0) sits at angle ``(j + 0.5 + e[j mod teeth]) · pitch`` from the
    start angle, ``e`` being :meth:`ToneWheelParams.edge_offsets`.

    Parameters
    ----------
    params : ToneWheelParams
        The ring and the capture.
    t0_s : float
        Start time [s].
    omega0_rad_s : float
        Wheel speed at the start [rad/s] (>= 0).
    """

    def __init__(self, params: ToneWheelParams, t0_s: float = 0.0, omega0_rad_s: float = 0.0):
        self.params = params
        self._pitch = params.pitch_rad
        self._edge_angles = tuple(
            (k + 0.5 + e) * self._pitch for k, e in enumerate(params.edge_offsets())
        )
        self._t = finite_input("t0_s", t0_s)
        self._omega = non_negative_input("omega_rad_s", omega0_rad_s)
        self._angle = 0.0
        self._edges = 0  # edges passed so far
        self._next_edge_angle = self._edge_angles[0]
        self._last_edge_t: float | None = None
        self._ref_edge_t: float | None = None
        self._ref_edges = 0
        self._held: float | None = None

    @property
    def t_s(self) -> float:
        """Time of the last update [s]."""
        return self._t

    @property
    def angle_rad(self) -> float:
        """Wheel angle integrated since the start [rad]."""
        return self._angle

    @property
    def edge_count(self) -> int:
        """Edges passed since the start."""
        return self._edges

    def edge_angle_rad(self, index: int) -> float:
        """Angle of edge ``index`` (0-based, counted from the start) [rad]."""
        revolutions, tooth = divmod(index, self.params.teeth)
        return revolutions * 2.0 * math.pi + self._edge_angles[tooth]

    def update(self, t_s: float, omega_rad_s: float) -> None:
        """Advance to ``t_s`` with the wheel at ``omega_rad_s`` there (ω linear since the last).

        Raises
        ------
        InputError
            If the time runs backwards or ω is negative or not finite (a tone wheel cannot
            tell the direction; the quarter car's wheel never turns backwards).
        """
        t1 = finite_input("t_s", t_s)
        w1 = non_negative_input("omega_rad_s", omega_rad_s)
        h = t1 - self._t
        if h < 0.0:
            raise InputError(f"t_s must not run backwards: {t1!r} after {self._t!r}")
        w0, theta0 = self._omega, self._angle
        theta1 = theta0 + 0.5 * h * (w0 + w1)
        alpha = (w1 - w0) / h if h > 0.0 else 0.0
        while self._next_edge_angle <= theta1 and h > 0.0:
            delta = self._next_edge_angle - theta0
            # θ(τ) − θ0 = ω0 τ + α τ²/2 = delta, in the form without cancellation for α → 0.
            root = math.sqrt(max(w0 * w0 + 2.0 * alpha * delta, 0.0))
            tau = min(max(2.0 * delta / (w0 + root), 0.0), h) if w0 + root > 0.0 else h
            self._on_edge(self._t + tau)
        self._t, self._omega, self._angle = t1, w1, theta1

    def _on_edge(self, t_s: float) -> None:
        resolution = self.params.capture_resolution_s
        stamp = math.floor(t_s / resolution) * resolution if resolution > 0.0 else t_s
        self._edges += 1
        self._next_edge_angle = self.edge_angle_rad(self._edges)
        self._last_edge_t = stamp
        if self._ref_edge_t is None:
            self._ref_edge_t, self._ref_edges = stamp, self._edges

    def sample(self) -> WheelSpeedReading:
        """The interface's reading at the time of the last update; starts the next window."""
        edges = self._edges - self._ref_edges
        last, ref = self._last_edge_t, self._ref_edge_t
        if last is not None and ref is not None and edges > 0 and last > ref:
            self._held = edges * self._pitch / (last - ref)
            self._ref_edge_t, self._ref_edges = last, self._edges
            return WheelSpeedReading(self._quantised(self._held), True, edges)
        if self._held is None or last is None:
            return WheelSpeedReading(0.0, False, 0)
        elapsed = self._t - last
        if elapsed >= self.params.standstill_timeout_s:
            return WheelSpeedReading(0.0, True, 0)
        bound = self._pitch / elapsed if elapsed > 0.0 else math.inf
        return WheelSpeedReading(self._quantised(min(self._held, bound)), True, 0)

    def _quantised(self, speed_rad_s: float) -> float:
        quantum = self.params.resolution_rad_s
        return speed_rad_s if quantum is None else round(speed_rad_s / quantum) * quantum
