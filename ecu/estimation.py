"""Friction-force estimation from the measured vehicle deceleration.

The FBL of eq. (13) cancels the tyre force μFz, which the paper assumes known. The ECU measures
only speeds, so the alternative to the nominal curve is to invert eq. (2),
m·dv/dt = −μFz − C·v², with dv/dt from the difference of successive vehicle-speed samples,
low-pass filtered (the speed arrives quantised, 0.01 m/s, and differencing amplifies that).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ecu.errors import require_positive
from ecu.model import NominalModel


@dataclass(frozen=True, slots=True)
class EstimatorState:
    """Previous speed sample (None before the first) and the filtered force estimate in N."""

    previous_speed_m_s: float | None = None
    force_n: float = 0.0


@dataclass(frozen=True, slots=True)
class FrictionEstimator:
    """First-order low-pass estimate of μFz from eq. (2).

    Parameters
    ----------
    model
        The ECU's nominal model (m and C).
    time_constant_s
        Filter time constant; the filter is discretised exactly (ZOH), so it behaves the
        same at 1 ms and 20 ms.
    """

    model: NominalModel
    time_constant_s: float = 0.05

    def __post_init__(self) -> None:
        require_positive(self, ("time_constant_s",))

    def initial_state(self) -> EstimatorState:
        """No sample yet, zero force (the vehicle is rolling freely before braking)."""
        return EstimatorState()

    def step(self, state: EstimatorState, speed_m_s: float, dt_s: float) -> EstimatorState:
        """Fold one vehicle-speed sample into the estimate.

        The raw force −m·Δv/Δt − C·v² is clipped to [0, 2·Fz] before filtering so that a
        speed glitch cannot drive the estimate negative or absurd.
        """
        return estimate(self.model, self.time_constant_s, state, speed_m_s, dt_s)


def estimate(
    model: NominalModel,
    time_constant_s: float,
    state: EstimatorState,
    speed_m_s: float,
    dt_s: float,
) -> EstimatorState:
    """:meth:`FrictionEstimator.step` without building the estimator (a per-sample hot path).

    `time_constant_s` must already be validated (positive), as the estimator's constructor does.
    """
    previous = state.previous_speed_m_s
    if previous is None:
        return EstimatorState(speed_m_s, state.force_n)
    accel = (speed_m_s - previous) / dt_s
    raw = -model.mass_kg * accel - model.drag_coeff_kg_m * speed_m_s**2
    if not math.isfinite(raw):
        return EstimatorState(speed_m_s, state.force_n)
    raw = min(max(raw, 0.0), 2.0 * model.normal_force_n)
    alpha = 1.0 - math.exp(-dt_s / time_constant_s)
    return EstimatorState(speed_m_s, state.force_n + alpha * (raw - state.force_n))
