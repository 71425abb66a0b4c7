"""Vehicle reference-speed estimator: wheel speed fused with a longitudinal accelerometer.

Production ABS has no vehicle-speed sensor; it builds a reference speed from the wheel speeds
and, where fitted, a longitudinal accelerometer (Kiencke & Nielsen, *Automotive Control
Systems*, 2nd ed., Springer 2005, on ABS reference velocity; Bosch, *Brakes, Brake Control and
Driver Assistance Systems*, Springer Vieweg 2014, on the ABS control cycle). The design here
is the Kalman-filter approach that Daiß & Kiencke compare with a fuzzy estimator ("Estimation
of vehicle speed: fuzzy-estimation in comparison with Kalman-filtering", IEEE Conf. Control
Applications, 1995): the accelerometer is the filter's input, the wheel's circumferential
speed r·ω its measurement, and a wheel that is not plausibly rolling is given no weight, so
through a slip excursion the filter extrapolates with the measured deceleration.

State ``x = (v, b)``: speed [m/s] and the accelerometer's offset [m/s²]. With ``a`` the
measured acceleration and ``dt`` the step::

    predict:  v⁻ = v + ((a_prev + a)/2 − b)·dt,  b⁻ = b,  P⁻ = F P Fᵀ + diag((σa·dt)², σb²·dt)
    update:   z = r·ω,  K = P⁻Hᵀ / (H P⁻ Hᵀ + σw²),  x = x⁻ + K (z − v⁻),  H = (1, 0)

(the trapezoid over the two samples is exact for a linearly changing deceleration; a step in
the deceleration costs at most Δa·dt/2). The offset is learnt only while the car coasts
(|a| below ``offset_learning_max_accel_m_s2``): a braked tyre rolls with a slip proportional
to its force, so under braking r·ω sits below v by an amount the filter would otherwise read
as an accelerometer offset and then integrate through every extrapolation. While braking the
update corrects v only (K_b = 0, the offset kept as a considered, not estimated, parameter).

The wheel is used (the update runs) only when it is plausibly rolling:

- it reads above ``(1 − slip_gate)·v⁻ − gate_floor_m_s`` (a braked wheel is never faster than
  the car, so a wheel above the estimate is always used: the estimate is low), and
- its acceleration r·Δω/dt is within ``wheel_accel_gate_m_s2`` of the measured body
  acceleration (a wheel spinning down faster than the car is entering a slip excursion; one
  spinning up faster is still recovering from one).

A wheel above ``(1 + slip_gate)·v⁻ + gate_floor_m_s`` restarts the estimate from the wheel
(v = r·ω, P_vv = σw², offset kept): the quarter car's wheel is not driven, so it cannot turn
faster than the car rolls, and the estimate is lost low (the reference speed of an ABS follows
the fastest wheel upward; Kiencke & Nielsen). As an innovation, a filter converged on a
standing wheel would follow a car found fast only slowly and read the jump as an offset.

Release phases (Bosch, *Brakes, Brake Control and Driver Assistance Systems*, on the ABS
control cycle: in the pressure-reduction phase the wheel re-accelerates to the vehicle speed,
and that is when the reference speed is corrected): when the caller says the brake is released
and the wheel has rolled with the body for ``release_settle_s`` (the deceleration gate: it has
spun up and no longer accelerates faster than the car; a sample or two at the bottom of an
excursion, where it turns from spinning down to spinning up, do not qualify), a wheel below the
slip gate is the vehicle speed, not a slip
excursion, and the estimate restarts from it as above. Without it an estimate that has drifted
high stays high: the controller, holding its slip on the wrong speed, releases the brake, and
the free-rolling wheel, below the gate, is never used again (on ice with FBL+PID the stop then
does not end in 30 s).

Contracts the tests check: with exact inputs a constant deceleration is tracked exactly; an
update moves the estimate to between the prediction and the wheel (0 <= K₁ <= 1), so one sample
drags it by at most ``slip_gate·v⁻ + gate_floor_m_s``; while the wheel is rejected the error
grows by the residual offset times the time (``(b_true − b)·T``). Known limit: a slip creeping
up so slowly that both gates pass (slip rate·v below the deceleration gate) is followed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

from ecu.errors import require, require_non_negative, require_positive


@dataclass(frozen=True, slots=True)
class SpeedEstimatorParams:
    """Tuning of the reference-speed filter.

    Parameters
    ----------
    wheel_radius_m : float
        The ECU's rolling radius r [m] (a wrong r scales the wheel's speed).
    accel_noise_m_s2 : float
        Standard deviation of one accelerometer sample [m/s²] (process noise (σa·dt)² on v).
    bias_walk_m_s2_sqrt_s : float
        Random walk of the accelerometer offset σb [m/s²/√s] (slow drift, grade changes).
    initial_bias_std_m_s2 : float
        Prior standard deviation of the offset [m/s²] (the offset is unknown at start).
    wheel_noise_m_s : float
        Standard deviation of r·ω [m/s] (quantum, tone-wheel pitch error, rolling slip).
    slip_gate : float
        Largest relative shortfall of the wheel below the prediction that is still used [-].
    gate_floor_m_s : float
        Absolute allowance added to the slip gate [m/s] (keeps the gate open at low speed).
    wheel_accel_gate_m_s2 : float
        Largest difference between the wheel's acceleration and the measured body
        acceleration that is still used [m/s²].
    offset_learning_max_accel_m_s2 : float
        The offset is learnt only while the measured |acceleration| is below this [m/s²].
    release_settle_s : float
        How long a released wheel must have rolled with the body before it is taken as the
        vehicle speed [s] (a wheel at the bottom of a slip excursion matches the body's
        acceleration for a sample or two while it turns from spinning down to spinning up).
    """

    wheel_radius_m: float = 0.3
    accel_noise_m_s2: float = 0.05
    bias_walk_m_s2_sqrt_s: float = 0.005
    initial_bias_std_m_s2: float = 0.2
    wheel_noise_m_s: float = 0.05
    slip_gate: float = 0.05
    gate_floor_m_s: float = 0.1
    wheel_accel_gate_m_s2: float = 4.0
    offset_learning_max_accel_m_s2: float = 1.0
    release_settle_s: float = 0.1

    def __post_init__(self) -> None:
        require_positive(self, ("wheel_radius_m", "wheel_noise_m_s", "wheel_accel_gate_m_s2"))
        require_non_negative(
            self,
            ("accel_noise_m_s2", "bias_walk_m_s2_sqrt_s", "initial_bias_std_m_s2",
             "gate_floor_m_s", "offset_learning_max_accel_m_s2", "release_settle_s"),
        )  # fmt: skip
        require(0.0 <= self.slip_gate < 1.0, "slip_gate must be in [0, 1)")


@dataclass(frozen=True, slots=True)
class SpeedEstimate:
    """Filter state; ``speed_m_s`` is the reference speed once ``initialised``.

    Parameters
    ----------
    speed_m_s : float
        Reference speed v [m/s] (>= 0).
    bias_m_s2 : float
        Estimated accelerometer offset b [m/s²].
    p_vv, p_vb, p_bb : float
        Covariance of (v, b) [m²/s², m²/s³, m²/s⁴].
    initialised : bool
        False until the first valid wheel speed (the car is taken to roll freely then).
    wheel_used : bool
        Whether the last step's wheel speed updated the estimate.
    extrapolated_s : float
        Time since the wheel was last used [s].
    previous_wheel_m_s : float or None
        The last valid r·ω [m/s] (for the wheel's deceleration).
    accel_m_s2 : float or None
        The last valid accelerometer sample [m/s²] (held over a missing one).
    rejected_inputs : int
        Steps with a non-finite or invalid input or a non-positive dt (counted, never raised).
    released_rolling_s : float
        Time the brake has been released with the wheel rolling with the body [s].
    """

    speed_m_s: float = 0.0
    bias_m_s2: float = 0.0
    p_vv: float = 0.0
    p_vb: float = 0.0
    p_bb: float = 0.0
    initialised: bool = False
    wheel_used: bool = False
    extrapolated_s: float = 0.0
    previous_wheel_m_s: float | None = None
    accel_m_s2: float | None = None
    rejected_inputs: int = 0
    released_rolling_s: float = 0.0


@dataclass(frozen=True, slots=True)
class SpeedEstimator:
    """The reference-speed filter; pure: :meth:`step` returns the next state."""

    params: SpeedEstimatorParams = SpeedEstimatorParams()

    def initial_state(self) -> SpeedEstimate:
        """Uninitialised: the first valid wheel speed sets v, with the prior on the offset."""
        return SpeedEstimate(p_bb=self.params.initial_bias_std_m_s2**2)

    def step(
        self,
        state: SpeedEstimate,
        wheel_speed_rad_s: float,
        accel_m_s2: float | None,
        dt_s: float,
        wheel_valid: bool = True,
        brake_released: bool = False,
    ) -> SpeedEstimate:
        """Fold one sample of wheel speed and acceleration into the estimate.

        Parameters
        ----------
        state : SpeedEstimate
            The previous state.
        wheel_speed_rad_s : float
            Measured wheel speed ω [rad/s].
        accel_m_s2 : float or None
            Measured longitudinal acceleration [m/s²] (negative braking); None when the
            sample is missing or invalid (the last valid one is held).
        dt_s : float
            Time since the previous step [s].
        wheel_valid : bool
            The wheel speed's validity bit.
        brake_released : bool
            The caller (the ECU) has released the brake: its command holds no more torque than
            a free-rolling wheel's slip needs. A wheel that then rolls with the body (the
            deceleration gate) is taken as the vehicle speed (module docstring, release
            phases).

        Returns
        -------
        SpeedEstimate
            The next state. A non-positive or non-finite ``dt_s`` leaves it unchanged but for
            ``rejected_inputs``.
        """
        p = self.params
        rejected = state.rejected_inputs
        if not (math.isfinite(dt_s) and dt_s > 0.0):
            return replace(state, rejected_inputs=rejected + 1)
        accel = state.accel_m_s2
        if accel_m_s2 is not None and math.isfinite(accel_m_s2):
            accel = float(accel_m_s2)
        else:
            rejected += 1
        wheel: float | None = None
        if wheel_valid and math.isfinite(wheel_speed_rad_s) and wheel_speed_rad_s >= 0.0:
            wheel = p.wheel_radius_m * float(wheel_speed_rad_s)
        elif wheel_valid:
            rejected += 1
        if not state.initialised:
            if wheel is None:
                return replace(state, accel_m_s2=accel, rejected_inputs=rejected)
            return replace(
                state,
                speed_m_s=wheel,
                p_vv=p.wheel_noise_m_s**2,
                initialised=True,
                wheel_used=True,
                previous_wheel_m_s=wheel,
                accel_m_s2=accel,
                rejected_inputs=rejected,
            )
        measured = accel if accel is not None else 0.0
        previous = state.accel_m_s2 if state.accel_m_s2 is not None else measured
        body_accel = measured - state.bias_m_s2
        v = state.speed_m_s + (0.5 * (previous + measured) - state.bias_m_s2) * dt_s
        p_vv = state.p_vv - 2.0 * dt_s * state.p_vb + dt_s * dt_s * state.p_bb
        p_vv += (p.accel_noise_m_s2 * dt_s) ** 2
        p_vb = state.p_vb - dt_s * state.p_bb
        p_bb = state.p_bb + p.bias_walk_m_s2_sqrt_s**2 * dt_s
        bias = state.bias_m_s2
        used = wheel is not None and self._plausible(wheel, v, state, body_accel, dt_s)
        rolling = (
            brake_released
            and wheel is not None
            and wheel > 0.0  # a wheel still locked is not rolling, whatever its deceleration
            and self._rolls_with_body(wheel, state, body_accel, dt_s)
        )
        released_rolling_s = state.released_rolling_s + dt_s if rolling else 0.0
        released = released_rolling_s >= p.release_settle_s - 1e-9  # n steps of dt sum to n·dt
        if wheel is not None and (
            wheel > (1.0 + p.slip_gate) * v + p.gate_floor_m_s
            or (released and wheel < (1.0 - p.slip_gate) * v - p.gate_floor_m_s)
        ):
            # An undriven wheel never turns faster than the car rolls: far above the
            # prediction, the estimate is lost low (a start from a standstill reading, a stop
            # series' next start). Restarted from the wheel, as at initialisation: such an
            # innovation says nothing about the accelerometer's offset, which is kept.
            v, p_vv, p_vb = wheel, p.wheel_noise_m_s**2, 0.0
            used = True
        elif used and wheel is not None:
            s = p_vv + p.wheel_noise_m_s**2
            k_v = p_vv / s
            coasting = abs(measured) < p.offset_learning_max_accel_m_s2
            k_b = p_vb / s if coasting else 0.0
            innovation = wheel - v
            v += k_v * innovation
            bias += k_b * innovation
            p_bb -= k_b * p_vb
            p_vv, p_vb = (1.0 - k_v) * p_vv, (1.0 - k_v) * p_vb
        return SpeedEstimate(
            speed_m_s=max(v, 0.0),
            bias_m_s2=bias,
            p_vv=p_vv,
            p_vb=p_vb,
            p_bb=p_bb,
            initialised=True,
            wheel_used=used,
            extrapolated_s=0.0 if used else state.extrapolated_s + dt_s,
            previous_wheel_m_s=state.previous_wheel_m_s if wheel is None else wheel,
            accel_m_s2=accel,
            rejected_inputs=rejected,
            released_rolling_s=released_rolling_s,
        )

    def _plausible(
        self,
        wheel_m_s: float,
        predicted_m_s: float,
        state: SpeedEstimate,
        body_accel_m_s2: float,
        dt_s: float,
    ) -> bool:
        """The wheel is rolling: inside the slip gate and accelerating with the body."""
        p = self.params
        if wheel_m_s >= predicted_m_s:
            return True
        if wheel_m_s < (1.0 - p.slip_gate) * predicted_m_s - p.gate_floor_m_s:
            return False
        return self._rolls_with_body(wheel_m_s, state, body_accel_m_s2, dt_s)

    def _rolls_with_body(
        self, wheel_m_s: float, state: SpeedEstimate, body_accel_m_s2: float, dt_s: float
    ) -> bool:
        """The wheel's acceleration is within the gate of the body's (or not known yet)."""
        previous = state.previous_wheel_m_s
        if previous is None:
            return True
        wheel_accel = (wheel_m_s - previous) / dt_s
        return abs(wheel_accel - body_accel_m_s2) <= self.params.wheel_accel_gate_m_s2
