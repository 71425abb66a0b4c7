"""Reference-speed estimator against closed forms: deceleration, slip excursions, offset drift."""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np
import pytest

from ecu.errors import ParameterError
from ecu.speed_estimator import SpeedEstimate, SpeedEstimator, SpeedEstimatorParams

R = 0.3
DT = 0.01
EST = SpeedEstimator(SpeedEstimatorParams(wheel_radius_m=R))


def _run(
    estimator: SpeedEstimator,
    speed: Callable[[float], float],
    slip: Callable[[float], float],
    accel: Callable[[float], float],
    t_end_s: float,
    wheel_noise_m_s: float = 0.0,
    seed: int = 0,
) -> tuple[list[float], list[SpeedEstimate]]:
    """Estimate from samples at DT; returns (true speeds, states) from t = DT on."""
    rng = np.random.default_rng(seed)
    state = estimator.step(estimator.initial_state(), speed(0.0) / R, accel(0.0), DT)
    truth, states = [], []
    for k in range(1, round(t_end_s / DT) + 1):
        t = k * DT
        wheel = speed(t) * (1.0 - slip(t)) + wheel_noise_m_s * float(rng.standard_normal())
        state = estimator.step(state, max(wheel, 0.0) / R, accel(t), DT)
        truth.append(speed(t))
        states.append(state)
    return truth, states


def _excursions(t: float, period_s: float = 0.15, rolling_slip: float = 0.02) -> float:
    """ABS-like slip: a dip to 0.5 over 60 ms each period, back to the rolling slip."""
    phase = (t % period_s) / 0.06
    return rolling_slip + (0.5 - rolling_slip) * math.sin(math.pi * phase) ** 2 * (phase < 1.0)


@pytest.mark.parametrize("slip", [0.0, 0.2])
def test_constant_deceleration_with_ideal_sensors_is_tracked_exactly(slip: float) -> None:
    # slip 0: the wheel is used every step; slip 0.2: never (pure extrapolation). Both exact.
    truth, states = _run(EST, lambda t: 30.0 - 8.0 * t, lambda t: slip, lambda t: -8.0, 3.0)
    assert all(s.wheel_used == (slip == 0.0) for s in states)
    for v, s in zip(truth, states, strict=True):
        assert s.speed_m_s == pytest.approx(v, abs=1e-9)


def test_slip_excursions_do_not_drag_the_estimate_down() -> None:
    def speed(t: float) -> float:
        return 30.0 - 8.0 * t

    truth, states = _run(EST, speed, _excursions, lambda t: -8.0, 3.0)
    assert any(not s.wheel_used for s in states)  # the dips were rejected
    assert any(s.wheel_used for s in states[50:])  # and the rolling wheel used again
    p = EST.params
    for v, s in zip(truth, states, strict=True):
        # Exact body deceleration: only used wheels move the estimate, each at most to the
        # wheel, which the gate keeps within slip_gate·v + floor below the estimate.
        assert s.speed_m_s >= v * (1.0 - p.slip_gate) - p.gate_floor_m_s
        assert s.speed_m_s <= v + 1e-9  # never above the truth: the wheel is never faster
        # The rolling wheel's 2 % slip is inside the gate and the only error left: 2 % of the
        # speed when the wheel was last used, carried unchanged through the excursion (and
        # decaying after it), so 2 % of the speed one 0.15 s excursion period earlier.
        assert v - s.speed_m_s <= 0.02 * (v + 8.0 * 0.15) + 1e-9


def test_a_mu_jump_during_an_excursion_is_followed_through_the_accelerometer() -> None:
    # Dry to ice at 1 s: deceleration 8 -> 1.5 m/s²; the wheel locks on the ice (slip 0.8
    # for 0.5 s) and recovers. The estimate extrapolates on the measured deceleration.
    def accel(t: float) -> float:
        return -8.0 if t < 1.0 else -1.5

    def speed(t: float) -> float:
        return 30.0 - 8.0 * t if t < 1.0 else 22.0 - 1.5 * (t - 1.0)

    def slip(t: float) -> float:
        return 0.8 if 1.0 <= t < 1.5 else 0.01

    truth, states = _run(EST, speed, slip, accel, 3.0)
    locked = [s for k, s in enumerate(states, start=1) if 1.0 < k * DT < 1.5]
    assert locked and not any(s.wheel_used for s in locked)
    worst = max(v - s.speed_m_s for v, s in zip(truth, states, strict=True))
    assert 0.0 <= worst <= 0.01 * 30.0 + 1e-9  # the rolling 1 % slip, not the lock


def test_offset_drift_over_an_extrapolation_is_offset_times_time() -> None:
    # Without offset learning (prior 0, no walk) a constant offset b integrates to b·T.
    params = SpeedEstimatorParams(
        wheel_radius_m=R, initial_bias_std_m_s2=0.0, bias_walk_m_s2_sqrt_s=0.0
    )
    offset = 0.15
    truth, states = _run(
        SpeedEstimator(params),
        lambda t: 30.0 - 6.0 * t,
        lambda t: 0.2,
        lambda t: -6.0 + offset,
        2.0,
    )
    for k, (v, s) in enumerate(zip(truth, states, strict=True), start=1):
        assert s.speed_m_s - v == pytest.approx(offset * k * DT, abs=1e-9)
        assert s.extrapolated_s == pytest.approx(k * DT)


def test_offset_is_learnt_while_rolling_and_the_drift_stays_in_the_filters_own_bound() -> None:
    offset, noise = 0.15, 0.05
    rng = np.random.default_rng(4)
    accel_noise = rng.standard_normal(1000)

    def accel(t: float) -> float:
        return (0.0 if t < 4.0 else -6.0) + offset + noise * accel_noise[round(t / DT) % 1000]

    def speed(t: float) -> float:
        return 30.0 if t < 4.0 else 30.0 - 6.0 * (t - 4.0)

    def slip(t: float) -> float:
        return 0.0 if t < 4.0 else 0.2  # rolling 4 s, then braking at a slip the gate rejects

    truth, states = _run(EST, speed, slip, accel, 6.0, wheel_noise_m_s=0.02, seed=9)
    learnt = states[round(4.0 / DT) - 2]
    assert learnt.wheel_used
    assert abs(learnt.bias_m_s2 - offset) < 3.0 * math.sqrt(learnt.p_bb)
    assert abs(learnt.bias_m_s2 - offset) < 0.05  # two thirds of the offset learnt at least
    for v, s in zip(truth[400:], states[400:], strict=True):
        assert not s.wheel_used
        # The filter's own 3σ bound covers the extrapolation error, plus the trapezoid's
        # Δa·dt/2 at the step of the deceleration.
        assert abs(s.speed_m_s - v) <= 3.0 * math.sqrt(s.p_vv) + 6.0 * DT / 2.0
    end = states[-1]
    assert abs(end.speed_m_s - truth[-1]) < offset * 2.0  # better than not learning (b·T)


def test_abs_cycles_with_noisy_sensors_stay_within_a_stated_error() -> None:
    rng = np.random.default_rng(2)
    accel_noise = rng.standard_normal(400)

    def speed(t: float) -> float:
        return 30.0 - 7.0 * t

    def accel(t: float) -> float:
        return -7.0 + 0.1 + 0.05 * accel_noise[round(t / DT) % 400]

    truth, states = _run(EST, speed, _excursions, accel, 3.5, wheel_noise_m_s=0.02, seed=3)
    errors = np.array([s.speed_m_s - v for v, s in zip(truth, states, strict=True)])
    rms, worst = float(np.sqrt(np.mean(errors**2))), float(np.max(np.abs(errors)))
    # The rolling wheel's 2 % slip (0.6 m/s at 30 m/s) bounds it; offset and noise add little.
    assert worst <= 0.02 * 30.0 + 0.1
    assert rms <= 0.02 * 30.0


def test_bad_samples_are_counted_and_never_raise() -> None:
    state = EST.step(EST.initial_state(), 100.0, -5.0, DT)
    assert state.initialised and state.speed_m_s == pytest.approx(30.0)
    held = EST.step(state, 100.0, -5.0, 0.0)
    assert held.rejected_inputs == 1 and held.speed_m_s == state.speed_m_s
    nan_wheel = EST.step(state, math.nan, -5.0, DT)
    assert nan_wheel.rejected_inputs == 1 and not nan_wheel.wheel_used
    assert nan_wheel.speed_m_s == pytest.approx(30.0 - 5.0 * DT)  # extrapolated
    no_accel = EST.step(nan_wheel, math.nan, None, DT)
    assert no_accel.speed_m_s == pytest.approx(30.0 - 10.0 * DT)  # the last sample held
    invalid = EST.step(no_accel, 100.0, -5.0, DT, wheel_valid=False)
    assert not invalid.wheel_used and invalid.rejected_inputs == no_accel.rejected_inputs
    unset = EST.step(EST.initial_state(), 100.0, -5.0, DT, wheel_valid=False)
    assert not unset.initialised


def test_bad_parameters_raise() -> None:
    for bad in ({"wheel_radius_m": 0.0}, {"slip_gate": 1.0}, {"accel_noise_m_s2": -1.0}):
        with pytest.raises(ParameterError):
            SpeedEstimatorParams(**bad)  # type: ignore[arg-type]


def test_a_wheel_above_a_converged_low_estimate_lifts_it_at_once() -> None:
    """Converged on a standing wheel, then the wheel reads 20 m/s (a stop series' next start):
    one step restarts the estimate at the wheel (an undriven wheel is never faster than the
    car), where the Kalman gain alone would take many samples, and the offset is untouched."""
    state = EST.initial_state()
    for _ in range(500):
        state = EST.step(state, 0.0, 0.0, DT)
    gain = state.p_vv / (state.p_vv + EST.params.wheel_noise_m_s**2)
    assert gain < 0.5  # the update alone would leave it far below
    bias = state.bias_m_s2
    state = EST.step(state, 20.0 / R, 0.0, DT)
    assert state.wheel_used
    assert state.speed_m_s == pytest.approx(20.0)
    assert state.bias_m_s2 == bias
    assert state.p_vv == pytest.approx(EST.params.wheel_noise_m_s**2)


def test_release_phase_resynchronises_a_drifted_estimate_only_on_a_rolling_wheel() -> None:
    """The estimate has drifted 1 m/s high while the controller held the wheel in slip; the
    brake is then released and the wheel rolls freely with the body (both at 0.5 m/s²
    deceleration). Without the release flag the wheel, below the slip gate, is never used;
    with it, after release_settle_s of rolling the estimate is the wheel. A locked wheel
    (reading 0) never resynchronises it."""
    decel, v_true = 0.5, 6.0
    state = EST.step(EST.initial_state(), (v_true + 1.0) / R, -decel, DT)  # 1 m/s high
    settle_steps = math.ceil(EST.params.release_settle_s / DT)
    plain, released, locked = state, state, state
    for k in range(1, settle_steps + 3):  # the first step is the jump down: not rolling yet
        v = v_true - decel * k * DT
        plain = EST.step(plain, v / R, -decel, DT)
        released = EST.step(released, v / R, -decel, DT, brake_released=True)
        locked = EST.step(locked, 0.0, -decel, DT, brake_released=True)
        if k < settle_steps:
            assert not released.wheel_used
    assert not plain.wheel_used and plain.speed_m_s == pytest.approx(v + 1.0, abs=0.01)
    assert released.wheel_used and released.speed_m_s == pytest.approx(v, abs=0.01)
    assert not locked.wheel_used and locked.speed_m_s == pytest.approx(v + 1.0, abs=0.01)
