"""Tone-wheel sensor against closed forms: constant ω, constant deceleration, pitch error."""

from __future__ import annotations

import math

import pytest

from dbc import load_database
from plant.actuator import ActuatorParams
from plant.errors import InputError, ParameterError
from plant.road import constant
from plant.tyre import DRY
from plant.vehicle import QuarterCar
from plant.wheel_sensor import ToneWheelParams, ToneWheelSensor

IDEAL = ToneWheelParams(pitch_error_std=0.0, capture_resolution_s=0.0)
PITCH = 2.0 * math.pi / 48


def _run(
    sensor: ToneWheelSensor,
    omega: object,
    t_end_s: float,
    step_s: float = 1e-3,
    sample_s: float = 10e-3,
) -> list[tuple[float, float, bool, int]]:
    """Feed ω(t) at every step, sample every ``sample_s``: (t, reading, valid, edges)."""
    readings = []
    steps_per_sample = round(sample_s / step_s)
    for k in range(1, round(t_end_s / step_s) + 1):
        t = k * step_s
        sensor.update(t, omega(t))  # type: ignore[operator]
        if k % steps_per_sample == 0:
            r = sensor.sample()
            readings.append((t, r.speed_rad_s, r.valid, r.edges))
    return readings


@pytest.mark.parametrize("omega", [100.0, 33.3, 7.0])
def test_constant_speed_reads_exactly_omega(omega: float) -> None:
    sensor = ToneWheelSensor(IDEAL, omega0_rad_s=omega)
    readings = _run(sensor, lambda t: omega, 0.5)
    second_edge_s = 1.5 * PITCH / omega  # edges at (j + 0.5) pitch
    for t, speed, valid, _ in readings:
        assert valid == (t >= second_edge_s)  # invalid until two edges were seen
        if valid:
            assert speed == pytest.approx(omega, rel=1e-12)


def test_edges_sit_at_their_angles_for_constant_speed() -> None:
    sensor = ToneWheelSensor(IDEAL, omega0_rad_s=50.0)
    sensor.update(1.0, 50.0)
    assert sensor.angle_rad == pytest.approx(50.0, rel=1e-15)
    # Edge j at (j + 0.5) pitch: floor(50/pitch − 0.5) + 1 edges passed in 50 rad.
    assert sensor.edge_count == math.floor(50.0 / PITCH - 0.5) + 1


@pytest.mark.parametrize("step_s", [1e-3, 2e-3, 0.25e-3])
def test_constant_deceleration_reads_the_mean_over_the_window(step_s: float) -> None:
    w0, decel = 100.0, 200.0  # rad/s, rad/s²
    sensor = ToneWheelSensor(IDEAL, omega0_rad_s=w0)
    readings = _run(sensor, lambda t: w0 - decel * t, 0.4, step_s=step_s)

    def edge_time(j: int) -> float:  # w0 t − a t²/2 = (j + 0.5) pitch
        angle = (j + 0.5) * PITCH
        return (w0 - math.sqrt(w0 * w0 - 2.0 * decel * angle)) / decel

    passed, reference = 0, 0
    for t, speed, valid, edges in readings:
        while edge_time(passed) <= t:
            passed += 1
        if passed - reference < 1 or passed < 2:
            continue
        t_ref, t_last = edge_time(reference), edge_time(passed - 1)
        assert valid and edges == passed - 1 - reference
        # Mean of a linear ω over the window = ω at the window's midpoint time.
        assert speed == pytest.approx(w0 - decel * 0.5 * (t_ref + t_last), rel=1e-9)
        reference = passed - 1


def test_pitch_error_gives_the_predicted_bias_per_tooth() -> None:
    params = ToneWheelParams(pitch_error_std=0.01, seed=7, capture_resolution_s=0.0)
    e = params.edge_offsets()
    assert max(abs(x) for x in e) > 0.005  # the ring really has errors
    omega = 100.0
    sensor = ToneWheelSensor(params, omega0_rad_s=omega)
    edge_period = PITCH / omega
    # Sample between nominal edges: each window holds exactly one edge period.
    for j in range(1, 3 * 48):
        t = (j + 1.0) * edge_period
        sensor.update(t, omega)
        reading = sensor.sample()
        if j < 2:
            continue
        assert reading.edges == 1
        # Edges j−1 and j are (1 + e_j − e_{j−1}) pitches apart, read as one nominal pitch.
        expected = omega / (1.0 + e[j % 48] - e[(j - 1) % 48])
        assert reading.speed_rad_s == pytest.approx(expected, rel=1e-9)


def test_pitch_error_averages_out_over_a_revolution() -> None:
    params = ToneWheelParams(pitch_error_std=0.01, seed=3, capture_resolution_s=0.0)
    omega = 80.0
    sensor = ToneWheelSensor(params, omega0_rad_s=omega)
    revolution_s = 2.0 * math.pi / omega
    sensor.update(0.1 * revolution_s, omega)
    sensor.sample()  # sets the reference on the first edge
    for k in range(1, 5):
        sensor.update((k + 0.1) * revolution_s, omega)
        reading = sensor.sample()
        assert reading.edges == 48
        assert reading.speed_rad_s == pytest.approx(omega, rel=1e-12)


def test_capture_resolution_error_is_within_one_tick_over_the_window() -> None:
    params = ToneWheelParams(pitch_error_std=0.0, capture_resolution_s=1e-6)
    omega = 300.0
    sensor = ToneWheelSensor(params, omega0_rad_s=omega)
    for _, speed, valid, edges in _run(sensor, lambda t: omega, 0.2):
        if valid:
            window_s = edges * PITCH / omega
            assert abs(speed - omega) <= omega * 1e-6 / (window_s - 1e-6) + 1e-9


def test_low_speed_holds_between_edges_then_decays_then_reads_zero() -> None:
    omega = 3.0  # an edge every 43.6 ms: most 10 ms samples see none
    sensor = ToneWheelSensor(IDEAL, omega0_rad_s=omega)
    readings = _run(sensor, lambda t: omega, 0.5)
    first_valid = next(i for i, r in enumerate(readings) if r[2])
    assert all(not r[2] and r[1] == 0.0 for r in readings[:first_valid])  # < 2 edges: invalid
    after = readings[first_valid:]
    assert sum(r[3] == 0 for r in after) > len(after) // 2  # starved samples
    for _, speed, valid, _ in after:
        assert valid and speed == pytest.approx(omega, rel=1e-12)  # held
    # The wheel locks: the reading falls as pitch/(t − t_last_edge), then reads 0.
    t_lock = 0.5
    sensor.update(t_lock + 1e-3, 0.0)
    edge_t = ((sensor.edge_count - 1) + 0.5) * PITCH / omega  # all edges came at constant ω
    for k in range(2, 40):
        t = t_lock + k * 10e-3
        sensor.update(t, 0.0)
        reading = sensor.sample()
        assert reading.valid and reading.edges == 0
        if t - edge_t >= IDEAL.standstill_timeout_s:
            assert reading.speed_rad_s == 0.0
        else:
            assert reading.speed_rad_s == pytest.approx(min(omega, PITCH / (t - edge_t)))


def test_reading_is_quantised_to_the_dbc_scale() -> None:
    scale = float(
        load_database().get_message_by_name("WHEEL_SPEED").get_signal_by_name("WheelSpeed").scale
    )
    params = ToneWheelParams(resolution_rad_s=scale)
    omega = 87.654321
    sensor = ToneWheelSensor(params, omega0_rad_s=omega)
    valid = [r for r in _run(sensor, lambda t: omega, 0.2) if r[2]]
    assert valid
    for _, speed, _, _ in valid:
        assert speed / scale == pytest.approx(round(speed / scale), abs=1e-9)
        assert abs(speed - omega) <= 0.5 * scale + omega * 0.01  # quantum + ring error


def test_trapezoid_error_on_a_curved_trajectory_is_within_its_bound() -> None:
    # ω(t) = 60 + 20 sin(2π·5 t): |ω''| <= 20 (10π)² rad/s³; steps of 2 ms.
    def omega(t: float) -> float:
        return 60.0 + 20.0 * math.sin(10.0 * math.pi * t)

    def angle(t: float) -> float:
        return 60.0 * t + 20.0 / (10.0 * math.pi) * (1.0 - math.cos(10.0 * math.pi * t))

    step = 2e-3
    sensor = ToneWheelSensor(IDEAL, omega0_rad_s=omega(0.0))
    readings = _run(sensor, omega, 0.6, step_s=step)
    angle_error_bound = 0.6 / step * step**3 / 12.0 * 20.0 * (10.0 * math.pi) ** 2
    assert abs(sensor.angle_rad - angle(0.6)) <= angle_error_bound
    for t, speed, valid, _ in readings[1:]:
        # Within 1 % of ω over the last 10 ms (ω moves by at most 6 rad/s in one window).
        assert valid and abs(speed - omega(t)) <= 7.0


def test_bad_inputs_raise() -> None:
    sensor = ToneWheelSensor(IDEAL, t0_s=1.0, omega0_rad_s=10.0)
    with pytest.raises(InputError):
        sensor.update(0.5, 10.0)
    with pytest.raises(InputError):
        sensor.update(1.1, -1.0)
    with pytest.raises(InputError):
        sensor.update(math.nan, 1.0)
    for bad in ({"teeth": 1}, {"pitch_error_std": -0.1}, {"standstill_timeout_s": 0.0}):
        with pytest.raises(ParameterError):
            ToneWheelParams(**bad)  # type: ignore[arg-type]


def test_fed_by_the_quarter_car_it_reads_within_the_window_and_sees_the_lock() -> None:
    # The intended coupling: the plant's RK4 steps feed (t, ω); a 120 bar step locks the wheel.
    car = QuarterCar(actuator=ActuatorParams.fast(), road=constant(DRY))
    state = car.initial_state(25.0)
    sensor = ToneWheelSensor(IDEAL, t0_s=state.t_s, omega0_rad_s=state.omega_rad_s)
    history = [(state.t_s, state.omega_rad_s)]
    locked_at: float | None = None
    for k in range(1, 600):
        state = car.step(state, 120.0, 1e-3)
        sensor.update(state.t_s, state.omega_rad_s)
        history.append((state.t_s, state.omega_rad_s))
        if locked_at is None and state.omega_rad_s == 0.0:
            locked_at = state.t_s
        if k % 10:
            continue
        reading = sensor.sample()
        recent = [w for t, w in history if t >= state.t_s - 20e-3]
        if reading.edges >= 1 and min(recent) > 20.0:  # the window lies inside the last 20 ms
            assert min(recent) - 1e-9 <= reading.speed_rad_s <= max(recent) + 1e-9
        if locked_at is not None and state.t_s - locked_at > IDEAL.standstill_timeout_s:
            assert reading.valid and reading.speed_rad_s == 0.0
    assert locked_at is not None and locked_at < 0.4
