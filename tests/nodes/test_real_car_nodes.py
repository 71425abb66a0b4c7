"""The real-car options through the nodes: tone wheel, accelerometer + estimator, valves.

Closed forms where they exist: a constant ω read by the tone wheel arrives on the bus as ω in
the DBC's resolution; a locked wheel reads 0 rad/s, valid; the valve modulator's build and
dump rates measured on PLANT_STATE equal the pure model's; the ECU's estimate of a constant
deceleration is exact to the signals' resolutions, on the wheel and on dead reckoning alone.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from ecu.supervision import Reason
from plant.accelerometer import AccelerometerParams
from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.errors import ParameterError
from plant.instruments import Hydraulics
from plant.limits import road_min_stopping_distance_m
from plant.node import PlantNode
from plant.params import VehicleParams
from plant.valves import HydraulicsState, build_and_dump_rates_bar_s
from plant.vehicle import STOP_SPEED_M_S
from plant.wheel_sensor import ToneWheelParams
from tests.nodes.nodekit import MS, brake_demand, command, corrupt, wheel_speed
from tools.nodes.stop_series import StopSeries
from vbus.node import Node
from vbus.presets import preset
from vbus.sim import Simulation

CODEC = Codec()
WHEEL_QUANTUM = float(
    CODEC.database.get_message_by_name("WHEEL_SPEED").get_signal_by_name("WheelSpeed").scale
)
SPEED_QUANTUM = float(
    CODEC.database.get_message_by_name("ECU_SPEED_ESTIMATE")
    .get_signal_by_name("ReferenceSpeed")
    .scale
)
ACCEL_QUANTUM = float(
    CODEC.database.get_message_by_name("LONG_ACCEL").get_signal_by_name("LongAccel").scale
)
# No drag and no bearing friction: a free-rolling car keeps v and ω exactly.
FRICTIONLESS = VehicleParams(drag_coeff_kg_m=0.0, bearing_friction_nm_s=0.0)


def run_plant(node: PlantNode, until_ns: int) -> list[tuple[int, str, dict[str, float]]]:
    """Tick the plant alone to ``until_ns``: (time, message, signals) of every frame."""
    out = []
    while not node.finished:
        due = node.next_deadline_ns()
        if due is None or due > until_ns:
            break
        for frame in node.on_tick(due):
            decoded = CODEC.decode(frame)
            out.append((due, decoded.name, dict(decoded.signals)))
    return out


def of(frames: list[tuple[int, str, dict[str, float]]], name: str) -> list[tuple[int, dict]]:
    return [(t, s) for t, n, s in frames if n == name]


# ---------------------------------------------------------------------------- tone wheel
def rolling_wheel_speeds(
    v0_m_s: float, ring: ToneWheelParams, until_ns: int
) -> list[tuple[int, dict]]:
    """WHEEL_SPEED of a frictionless car rolling freely at ``v0`` (constant ω) on ``ring``."""
    cfg = PlantConfig(
        vehicle=FRICTIONLESS,
        initial_speed_m_s=v0_m_s,
        driver=PanicStop(pressure_bar=0.0, ramp_s=0.0),
        wheel_sensor="tone-wheel",
        tone_wheel=ring,
    )
    return of(run_plant(PlantNode(cfg, codec=CODEC), until_ns), "WHEEL_SPEED")


def test_tone_wheel_constant_speed_arrives_in_dbc_resolution() -> None:
    """An ideal ring (no pitch error, exact stamps) at constant ω: every WHEEL_SPEED from the
    first one at t = 0 carries round(ω / quantum) · quantum, valid."""
    v0 = 80.0 / 3.6
    ring = ToneWheelParams(pitch_error_std=0.0, capture_resolution_s=0.0)
    frames = rolling_wheel_speeds(v0, ring, 500 * MS)
    omega = v0 / FRICTIONLESS.wheel_radius_m
    expected = round(omega / WHEEL_QUANTUM) * WHEEL_QUANTUM
    assert len(frames) == 51 and frames[0][0] == 0
    for _, signals in frames:
        assert signals["WheelSpeedValid"] == 1
        assert signals["WheelSpeed"] == pytest.approx(expected, abs=1e-9)
        assert signals["VehicleSpeedValid"] == 1  # measured: the oracle stays


def test_tone_wheel_pitch_error_bounded_and_averages_out() -> None:
    """With the default ring (pitch error σ 0.2 %, 1 µs stamps) each reading is off by at most
    the two window edges' position errors over the window's angle (plus a stamp and a
    quantum), and the time-weighted mean is ω (the windows telescope)."""
    v0 = 60.0 / 3.6
    ring = ToneWheelParams()
    frames = rolling_wheel_speeds(v0, ring, 2000 * MS)
    omega = v0 / FRICTIONLESS.wheel_radius_m
    worst_offset = max(abs(e) for e in ring.edge_offsets())
    edges_min = math.floor(omega * 0.010 / ring.pitch_rad)  # edges per 10 ms window, at least
    bound = omega * 2.0 * worst_offset / edges_min + omega * 2e-6 / 0.01 + WHEEL_QUANTUM
    readings = [s["WheelSpeed"] for _, s in frames]
    assert max(abs(r - omega) for r in readings) <= bound
    assert max(abs(r - omega) for r in readings) > WHEEL_QUANTUM  # the ring's error shows
    assert sum(readings) / len(readings) == pytest.approx(omega, abs=2 * WHEEL_QUANTUM)


def test_locked_wheel_reads_zero_valid_after_standstill_timeout() -> None:
    """No edges: the reading falls and, standstill_timeout_s after the last edge, is 0 rad/s
    with WheelSpeedValid 1 (a locked wheel is a measurement, not a sensor fault)."""
    cfg = PlantConfig(
        actuator=ActuatorParams.fast(),
        driver=PanicStop(pressure_bar=150.0, ramp_s=0.0),
        wheel_sensor="tone-wheel",
        plant_state_period_ns=MS,
    )
    node = PlantNode(cfg, codec=CODEC)
    frames = run_plant(node, 1500 * MS)
    locked_at = next(t for t, n, s in frames if n == "PLANT_STATE" and s["TrueSlip"] >= 0.9995)
    timeout_ns = round(cfg.tone_wheel.standstill_timeout_s * 1e9)
    after = [s for t, s in of(frames, "WHEEL_SPEED") if t >= locked_at + timeout_ns]
    assert after, "the stop ended before the standstill timeout"
    assert all(s["WheelSpeed"] == 0.0 and s["WheelSpeedValid"] == 1 for s in after)


# ---------------------------------------------------------------------------- valves
def caliper_crossing_s(samples: list[tuple[float, float]], level: float, rising: bool) -> float:
    """Linear interpolation of the first crossing of ``level`` in (t, p) samples."""
    for (t0, p0), (t1, p1) in itertools.pairwise(samples):
        if (p0 < level <= p1) if rising else (p0 > level >= p1):
            return t0 + (level - p0) / (p1 - p0) * (t1 - t0)
    raise AssertionError(f"no crossing of {level} bar")


def test_valve_step_build_and_dump_rates_through_the_node() -> None:
    """A 120 bar pedal step builds the caliper through the inlet valve; a 0 bar command with
    AbsActive then dumps it through the outlet. The 10-90 % rates read from PLANT_STATE's
    BrakeTorque (1 Nm = 0.1 bar at kb = 10, sampled every 1 ms) equal the modulator's own
    (plant.valves.build_and_dump_rates_bar_s) within 2 %."""
    master = 120.0
    cfg = PlantConfig(
        driver=PanicStop(pressure_bar=master, ramp_s=0.0),
        hydraulics="valves",
        plant_state_period_ns=MS,
        initial_speed_m_s=200.0 / 3.6,  # long enough a stop for both steps
    )
    kb = cfg.actuator.gain_nm_per_bar
    node = PlantNode(cfg, codec=CODEC)
    pressure: list[tuple[float, float]] = []
    t = 0
    counter = 0
    dump_from_ns = 400 * MS  # the build has settled at the master pressure by then
    while t <= 700 * MS:
        if t >= dump_from_ns and t % (10 * MS) == 0:
            node.on_frame(command(counter, pressure=0.0, active=1), t)
            counter += 1
        for frame in node.on_tick(t):
            decoded = CODEC.decode(frame)
            if decoded.name == "PLANT_STATE":
                pressure.append((t / 1e9, float(decoded.signals["BrakeTorque"]) / kb))
        t += MS
    build_samples = [(ts, p) for ts, p in pressure if ts < dump_from_ns / 1e9]
    dump_samples = [(ts, p) for ts, p in pressure if ts >= dump_from_ns / 1e9]
    low, high = 0.1 * master, 0.9 * master
    build = (high - low) / (
        caliper_crossing_s(build_samples, high, True) - caliper_crossing_s(build_samples, low, True)
    )
    dump = (high - low) / (
        caliper_crossing_s(dump_samples, low, False) - caliper_crossing_s(dump_samples, high, False)
    )
    pure_build, pure_dump = build_and_dump_rates_bar_s(cfg.valves, master)
    assert build == pytest.approx(pure_build, rel=0.02)
    assert dump == pytest.approx(pure_dump, rel=0.02)
    assert dump > 1.5 * build  # the asymmetry ABS is built around
    print(f"through the node: build {build:.0f} bar/s, dump {dump:.0f} bar/s")


def test_valves_need_conventional_authority() -> None:
    with pytest.raises(ParameterError, match="conventional"):
        PlantConfig(hydraulics="valves", hydraulics_authority="brake-by-wire")
    with pytest.raises(ParameterError, match="wheel_sensor"):
        PlantConfig(wheel_sensor="hall")  # type: ignore[arg-type]


# ---------------------------------------------------------------------------- accelerometer
def test_estimated_plant_sends_long_accel_and_no_vehicle_speed() -> None:
    """Estimated: LONG_ACCEL at its DBC period, first in each tick; VehicleSpeedValid 0. A
    noise-free, unbiased sensor on a frictionless free-rolling car reads 0 exactly."""
    cfg = PlantConfig(
        vehicle=FRICTIONLESS,
        driver=PanicStop(pressure_bar=0.0, ramp_s=0.0),
        vehicle_speed="estimated",
        accelerometer=AccelerometerParams(bias_m_s2=0.0, noise_std_m_s2=0.0),
    )
    frames = run_plant(PlantNode(cfg, codec=CODEC), 100 * MS)
    accel = of(frames, "LONG_ACCEL")
    assert [t for t, _ in accel] == [k * 10 * MS for k in range(11)]
    assert all(s == {"LongAccel": 0.0, "LongAccelValid": 1} for _, s in accel)
    assert all(s["VehicleSpeedValid"] == 0 for _, s in of(frames, "WHEEL_SPEED"))
    first_of_tick = next(n for t, n, _ in frames if t == 0)
    assert first_of_tick == "LONG_ACCEL"


# ---------------------------------------------------------------------------- ECU estimator
def long_accel(counter: int, accel: float, valid: int = 1) -> Frame:
    return CODEC.encode("LONG_ACCEL", {"LongAccel": accel, "LongAccelValid": valid}, counter)


def drive_ecu(
    ecu: EcuNode, speed_at, wheel_at, accel: float, until_ms: int, garbage_v: float = 99.0
) -> list[tuple[int, dict]]:
    """Feed the ECU LONG_ACCEL, WHEEL_SPEED (VehicleSpeed a garbage value, invalid) and
    BRAKE_DEMAND every 10 ms; returns the ECU_SPEED_ESTIMATE signals with the true speed."""
    out = []
    for k in range(until_ms // 10 + 1):
        t = k * 10 * MS
        ecu.on_frame(long_accel(k % 15, accel), t)
        frames = ecu.on_frame(wheel_speed(k % 15, wheel_at(t / 1e9), garbage_v, 1, 0), t)
        if k % 2 == 0:
            ecu.on_frame(brake_demand((k // 2) % 15, 0.0), t)
        for frame in frames:
            decoded = CODEC.decode(frame)
            if decoded.name == "ECU_SPEED_ESTIMATE":
                out.append((t, {**decoded.signals, "true": speed_at(t / 1e9)}))
        ecu.on_tick(t)
    return out


def test_ecu_estimate_of_constant_deceleration_is_exact_to_resolution() -> None:
    """A car decelerating at a constant 3 m/s² with its wheel rolling: the ECU's estimate,
    logged on ECU_SPEED_ESTIMATE, equals v(t) within the wheel's and the estimate's
    quantisation; VehicleSpeed (99 m/s, invalid) is never read."""
    radius = 0.3
    v0, decel = 20.0, 3.0

    def speed(t: float) -> float:
        return v0 - decel * t

    ecu = EcuNode(EcuConfig(controller="none", vehicle_speed="estimated"), codec=CODEC)
    logged = drive_ecu(ecu, speed, lambda t: speed(t) / radius, -decel, 3000)
    assert len(logged) == 301
    tolerance = radius * WHEEL_QUANTUM / 2 + SPEED_QUANTUM / 2 + 1e-9
    assert all(abs(s["ReferenceSpeed"] - s["true"]) <= tolerance for _, s in logged)
    assert all(s["ReferenceSpeedValid"] == 1 and s["WheelUsed"] == 1 for _, s in logged)
    assert ecu.rejected_total == 0  # VehicleSpeedValid 0 is no rejection when estimating
    assert ecu.state is EcuState.STANDBY


def test_ecu_dead_reckons_a_locked_wheel_exactly() -> None:
    """The wheel locks (reads 0) at 1 s: the filter rejects it and integrates the measured
    deceleration; the trapezoid is exact for a constant one, so the estimate stays on v(t)
    to the resolutions; ExtrapolationTime counts the time since the wheel was last used."""
    radius = 0.3
    v0, decel = 20.0, 6.0

    def speed(t: float) -> float:
        return v0 - decel * t

    def wheel(t: float) -> float:
        return speed(t) / radius if t < 1.0 else 0.0

    ecu = EcuNode(EcuConfig(controller="none", vehicle_speed="estimated"), codec=CODEC)
    logged = drive_ecu(ecu, speed, wheel, -decel, 2500)
    locked = [s for t, s in logged if t >= 1000 * MS]
    tolerance = radius * WHEEL_QUANTUM / 2 + SPEED_QUANTUM / 2 + 1e-6
    assert all(abs(s["ReferenceSpeed"] - s["true"]) <= tolerance for s in locked)
    assert all(s["WheelUsed"] == 0 for s in locked)
    assert locked[-1]["ExtrapolationTime"] == pytest.approx(1.5, abs=0.011)


def test_long_accel_is_supervised() -> None:
    """A bad CRC is counted against LONG_ACCEL; LongAccelValid 0 is an invalid frame; the
    message stopping is a receive timeout and a FAULT after 4 periods."""
    ecu = EcuNode(EcuConfig(controller="none", vehicle_speed="estimated"), codec=CODEC)
    ecu.on_frame(long_accel(0, -1.0), 0)
    ecu.on_frame(wheel_speed(0, 70.0, 0.0, 1, 0), 0)
    ecu.on_frame(brake_demand(0, 0.0), 0)
    assert ecu.state is EcuState.STANDBY
    ecu.on_frame(corrupt(long_accel(1, -1.0)), 5 * MS)
    ecu.on_frame(long_accel(2, -1.0, valid=0), 8 * MS)
    by_message = ecu.rejected_by_message["LONG_ACCEL"]
    assert by_message[Reason.CRC] == 1 and by_message[Reason.INVALID] == 1
    for k in range(1, 6):  # wheel and demand go on, the accelerometer has stopped
        t = k * 10 * MS
        ecu.on_frame(wheel_speed(k, 70.0, 0.0, 1, 0), t)
        ecu.on_frame(brake_demand(k, 0.0), t)
        ecu.on_tick(t)
    assert ecu.state is EcuState.FAULT
    assert "FaultRxTimeout" in ecu.faults(50 * MS)


def test_measured_ecu_ignores_long_accel_and_needs_vehicle_speed() -> None:
    """The default ECU does not consume LONG_ACCEL and rejects VehicleSpeedValid 0."""
    ecu = EcuNode(EcuConfig(controller="none"), codec=CODEC)
    ecu.on_frame(long_accel(0, -1.0), 0)
    ecu.on_frame(wheel_speed(0, 70.0, 0.0, 1, 0), 0)
    assert "LONG_ACCEL" not in ecu.rejected_by_message
    assert ecu.rejected_by_message["WHEEL_SPEED"][Reason.INVALID] == 1
    assert ecu.speed_estimate is None


#: The valve car's stopping distance over microscopic differences of its start [m]: the
#: lowest and highest of the single stop over its first frame's instant, the tone wheel's
#: phase, the accelerometer's seed and its initial speed, rounded outward
#: (test_stop_series_start_after_parked_standstill_with_estimated_speed).
VALVE_STOP_RANGE_M = (30.1, 36.8)
#: The same of the series' stop over its start instant, which starts with the offset the ECU
#: learnt from the parked car's accelerometer, rounded outward.
SERIES_VALVE_STOP_RANGE_M = (30.6, 38.5)


class _Sampled:
    """A node whose plant's (v, distance) is sampled after every call it gets."""

    def __init__(self, node: Node, plant_of: Callable[[], PlantNode | None]) -> None:
        self.node = node
        self._plant_of = plant_of
        self.samples: list[tuple[float, float]] = []

    def _sample(self, out: list[Frame]) -> list[Frame]:
        plant = self._plant_of()
        if plant is not None:
            self.samples.append((plant.state.v_m_s, plant.state.distance_m))
        return out

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return self._sample(self.node.on_frame(frame, now_ns))

    def on_tick(self, now_ns: int) -> list[Frame]:
        return self._sample(self.node.on_tick(now_ns))

    def next_deadline_ns(self) -> int | None:
        return self.node.next_deadline_ns()

    def distance_at_m(self, speed_m_s: float) -> float:
        """The distance travelled when the car first slowed to ``speed_m_s`` (interpolated)."""
        for (v0, d0), (v1, d1) in itertools.pairwise(self.samples):
            if v0 >= speed_m_s > v1:
                return d0 + (v0 - speed_m_s) / (v0 - v1) * (d1 - d0)
        raise AssertionError(f"the car never slowed to {speed_m_s} m/s")


def real_car(hydraulics: Hydraulics) -> PlantConfig:
    """The 80 km/h panic stop on dry asphalt with the tone wheel, the estimated speed and
    ``hydraulics``."""
    return PlantConfig(
        actuator=ActuatorParams.fast(),
        driver=PanicStop(pressure_bar=150.0, ramp_s=0.0),
        wheel_sensor="tone-wheel",
        vehicle_speed="estimated",
        hydraulics=hydraulics,
    )


def single_and_series_stop(hydraulics: Hydraulics) -> tuple[_Sampled, _Sampled, float, float]:
    """:func:`real_car`'s stop alone (a fresh plant and ECU), and as the first stop of
    brake-plant's series (standing parked until the ECU is ready). Returns both sampled and
    both stopping distances."""
    plant_cfg = real_car(hydraulics)
    ecu_cfg = EcuConfig(controller="fblpid", vehicle_speed="estimated")

    def run(plant: _Sampled, stop: Callable[[], bool]) -> None:
        sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
        sim.add_node("plant", plant)
        sim.add_node("ecu", EcuNode(ecu_cfg, codec=CODEC))
        sim.run(until_ns=40_000_000_000, stop=stop)

    single = PlantNode(plant_cfg, codec=CODEC)
    sampled_single = _Sampled(single, lambda: single)
    run(sampled_single, lambda: single.finished)
    series = StopSeries(plant_cfg, 1, 1_000_000_000, 10_000_000_000, CODEC)
    sampled_series = _Sampled(series, lambda: series.running)
    run(sampled_series, lambda: series.finished)
    result = series.results[0]
    assert result.completed and result.ecu_ready_at_start
    assert single.stopping_distance_m is not None and result.stopping_distance_m is not None
    return sampled_single, sampled_series, single.stopping_distance_m, result.stopping_distance_m


def test_stop_series_start_after_parked_standstill_with_estimated_speed() -> None:
    """brake-plant's stop series stands parked (0 rad/s, the accelerometer at rest) until the
    ECU is ready, then the car is at 80 km/h at once: the estimate converged on the standing
    wheel restarts from the wheel, and the stop is the single stop's.

    Behind the first-order hydraulics (tone wheel and estimated speed still on) that holds to
    1 %: started 0.1 to 1.0 s into the wait (10 ms steps) the series' stop is 29.52 to 29.80 m
    against the single stop's 29.71 m, and the single stop itself moves from 29.49 to 29.84 m
    over the instant of its first frames (0 to 3.9 ms after the pedal step, 0.1 ms steps).

    Behind the valves the stopping distance is not one number, whichever way the stop starts.
    The modulator's build/hold/dump logic switches on thresholds with a 5 ms minimum on-time:
    a command a fraction of a bar apart at one of its 1 ms decisions holds in one run and
    fires a dump pulse (at least 5 ms of dump) in the other. So any microscopic difference of
    the start (the first frames' instant, the tone wheel's phase, the accelerometer's noise)
    gives another pulse train. (The plant's integration adds none of its own: the logic
    decides on its fixed grid wherever frames cut the integration,
    test_a_valve_stop_does_not_depend_on_where_the_integration_is_cut; the tone wheel,
    interpolating ω between integration points, still sees the cuts.) Down to 30 km/h it
    averages out: the series reaches it within 0.2 % of the single stop's 26.04 m, the
    single stop over its first frames' instant within 25.96 to 26.16 m. Below about 20 km/h
    the pulse train decides whether a dump falls while the low-pressure accumulator is full:
    pump-limited, it keeps the wheel locked for some 0.3 s, FBL+PID's integral (no
    anti-windup, as in the paper) winds up through the lock, and after it the brake stays
    released for up to a second while the integral unwinds, the car rolling at about 13 km/h.
    So the whole stop lies anywhere in the range the same microscopic differences give it:
    the single stop 30.23 to 36.42 m over its first frames' instant (40 instants, 0 to
    3.9 ms), 30.33 to 36.73 m over the tone wheel's phase (40 phases, 1/40 of a pitch apart),
    30.21 to 36.30 m over the accelerometer's noise seed (40 seeds), 30.18 to 36.28 m over its
    initial speed (40 speeds, 0.1 mm/s steps). The series' stop starts from another state
    again: the ECU has learnt the accelerometer's offset from the parked car (0.013 m/s² after
    0.1 s standing, 0.095 m/s² from 0.5 s on: the sensor's 0.1 m/s² bias, less its noise),
    which the single stop's ECU starts without; over its start instant (0.1 to 1.0 s into the
    wait, 10 ms steps) it is 30.81 to 38.41 m on the parked schedule, 30.63 to 38.41 m half a
    period off it. With clamping anti-windup the single stop's range over the first frames'
    instant is 30.96 to 32.41 m. Asserted: the distance to 30 km/h within 1 %, both stops
    above the closed-form limit and inside their measured ranges (VALVE_STOP_RANGE_M,
    SERIES_VALVE_STOP_RANGE_M), not a tolerance around one sample of them."""
    single, series, single_m, series_m = single_and_series_stop("lag")
    assert series_m == pytest.approx(single_m, rel=0.01)

    single, series, single_m, series_m = single_and_series_stop("valves")
    to_30_kmh = 30.0 / 3.6
    assert series.distance_at_m(to_30_kmh) == pytest.approx(
        single.distance_at_m(to_30_kmh), rel=0.01
    )
    car = real_car("valves")
    limit_m = road_min_stopping_distance_m(
        car.road, car.vehicle, car.initial_speed_m_s, STOP_SPEED_M_S
    )
    for distance_m, (low_m, high_m) in (
        (single_m, VALVE_STOP_RANGE_M),
        (series_m, SERIES_VALVE_STOP_RANGE_M),
    ):
        assert distance_m > limit_m
        assert low_m <= distance_m <= high_m


class _ExtraCuts:
    """The plant, ticked also at ``first_ns + k·every_ns`` (between its own deadlines: it
    publishes nothing there, only integrates to that instant). Notes the valve hydraulics
    after every call."""

    def __init__(self, plant: PlantNode, first_ns: int, every_ns: int) -> None:
        self.plant = plant
        self._next_cut_ns, self._every_ns = first_ns, every_ns
        self.hydraulics: list[HydraulicsState] = []

    def _note(self, out: list[Frame]) -> list[Frame]:
        state = self.plant.hydraulics
        if state is not None and (not self.hydraulics or self.hydraulics[-1] is not state):
            self.hydraulics.append(state)
        return out

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        return self._note(self.plant.on_frame(frame, now_ns))

    def on_tick(self, now_ns: int) -> list[Frame]:
        while self._every_ns and self._next_cut_ns <= now_ns:
            self._next_cut_ns += self._every_ns
        return self._note(self.plant.on_tick(now_ns))

    def next_deadline_ns(self) -> int | None:
        deadline = self.plant.next_deadline_ns()
        if deadline is None or not self._every_ns:
            return deadline
        return min(deadline, self._next_cut_ns)


@pytest.mark.parametrize(("first_ns", "every_ns"), [(123_457, 700_001), (50_000, 333_333)])
def test_a_valve_stop_does_not_depend_on_where_the_integration_is_cut(
    first_ns: int, every_ns: int
) -> None:
    """The 80 km/h valve stop (FBL+PID, ideal sensors, measured speed), and the same with the
    plant also advanced to extra instants where nothing happens (every 0.7 or 0.33 ms, off
    every schedule): the valve logic decides on its own 1 ms grid and the hydraulics and their
    torque step on the plant's max_step_s grid, so the cuts change no decision. Asserted: the
    modulator's state at every grid instant, bit for bit (so every mode, coil and switch
    instant), and the stopping distance within 1e-4 m: the car's own integration does end a
    step at each cut (measured 2.4e-5 m). When the logic decided at every call's start and
    the steps were cut at every frame, the cuts moved the second mode switch by 4 µs and the
    distance by 1.4 and 4.3 m.

    Ideal sensors: the tone wheel interpolates ω linearly between the car's integration
    points, so a cut moves its edge times slightly, the command by a quantum, and then the
    pulse train; the accelerometer and estimator do not (measured speed off, estimated on:
    the decisions' inputs agree bit for bit for 2.4 s, distances within 4e-8 m)."""
    cfg = PlantConfig(
        actuator=ActuatorParams.fast(),
        driver=PanicStop(pressure_bar=150.0, ramp_s=0.0),
        hydraulics="valves",
    )

    def run(cut_every_ns: int) -> tuple[_ExtraCuts, float]:
        plant = PlantNode(cfg, codec=CODEC)
        cut = _ExtraCuts(plant, first_ns, cut_every_ns)
        sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
        sim.add_node("plant", cut)
        sim.add_node("ecu", EcuNode(EcuConfig(controller="fblpid"), codec=CODEC))
        sim.run(until_ns=40_000_000_000, stop=lambda: plant.finished)
        assert plant.stopping_distance_m is not None
        return cut, plant.stopping_distance_m

    plain, plain_m = run(0)
    cut, cut_m = run(every_ns)
    assert cut_m == pytest.approx(plain_m, abs=1e-4)
    # Seen at every frame's instant (about every 6 ms), the cut run's also between them.
    assert len(plain.hydraulics) > 300 and len(cut.hydraulics) > 2 * len(plain.hydraulics)
    seen = {state.t_s for state in plain.hydraulics}
    common = [state for state in cut.hydraulics if state.t_s in seen]
    assert common == plain.hydraulics
    assert {state.mode for state in common} == {"build", "hold", "dump"}


class _Received(EcuNode):
    """The ECU, noting every WHEEL_SPEED and LONG_ACCEL it is given: (time, name, signals),
    and the offset its speed estimate holds after each frame: (time, offset)."""

    def __init__(self, config: EcuConfig) -> None:
        super().__init__(config, codec=CODEC)
        self.received: list[tuple[int, str, dict[str, float | int | str]]] = []
        self.offsets: list[tuple[int, float]] = []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        name = CODEC.message_name(frame.arbitration_id)
        if name in ("WHEEL_SPEED", "LONG_ACCEL"):
            self.received.append((now_ns, name, dict(CODEC.decode(frame).signals)))
        out = super().on_frame(frame, now_ns)
        if self.speed_estimate is not None:
            self.offsets.append((now_ns, self.speed_estimate.bias_m_s2))
        return out


def parked_long_accel(accelerometer: AccelerometerParams, wait_ns: int) -> list[float]:
    """The LongAccel of every LONG_ACCEL a stop series sends while it waits, parked, for an
    ECU that never comes (all of them valid)."""
    cfg = PlantConfig(vehicle_speed="estimated", accelerometer=accelerometer)
    series = StopSeries(cfg, 1, 1_000_000_000, wait_ns, CODEC)
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", series)
    log = sim.run(until_ns=wait_ns - 1).log
    decoded = [CODEC.decode(entry.frame) for entry in log]
    accel = [d.signals for d in decoded if d.name == "LONG_ACCEL"]
    assert accel and all(signals["LongAccelValid"] == 1 for signals in accel)
    return [float(signals["LongAccel"]) for signals in accel]


def test_parked_long_accel_reads_the_accelerometer_at_rest() -> None:
    """A car standing on a level road has no acceleration, so its accelerometer reads its bias
    and noise: noise-free, exactly the bias in the DBC's resolution, every frame; with noise,
    a mean within 4 standard errors of the bias. Before, the parked series sent LongAccel 0
    exactly whatever the sensor, and an ECU learning the offset at standstill learnt 0."""
    bias_m_s2, noise_m_s2 = 0.1, 0.05
    exact = parked_long_accel(
        AccelerometerParams(bias_m_s2=bias_m_s2, noise_std_m_s2=0.0), 500 * MS
    )
    assert len(exact) == 50
    assert exact == [pytest.approx(round(bias_m_s2 / ACCEL_QUANTUM) * ACCEL_QUANTUM)] * 50
    noisy = parked_long_accel(
        AccelerometerParams(bias_m_s2=bias_m_s2, noise_std_m_s2=noise_m_s2), 2_000 * MS
    )
    mean = sum(noisy) / len(noisy)
    assert mean == pytest.approx(bias_m_s2, abs=4 * noise_m_s2 / math.sqrt(len(noisy)))
    assert len(set(noisy)) > 3  # noise, not a constant


def test_stop_series_start_on_the_parked_schedule_sends_only_the_stops_frames() -> None:
    """The wait for the ECU ends before it is ready (100 ms: it needs three status frames,
    100 ms apart): the stop starts on the parked schedule, at an instant a parked WHEEL_SPEED
    and LONG_ACCEL are due too. Only the stop's are sent then, so the ECU never pairs the
    standing wheel with the braking car's first LONG_ACCEL, and its estimate learns nothing
    from the stop's start: the offset it learnt from the parked car's accelerometer (its bias,
    while standing) is the one it brakes with (the offset is learnt only while coasting, below
    1 m/s², and the car brakes from the start). Before, the parked WHEEL_SPEED (0 rad/s) went
    out behind the stop's first LONG_ACCEL (-0.96 m/s², coasting by that rule): a car
    decelerating at standstill, from which the estimator learnt an offset of -0.0034 m/s²."""
    plant_cfg = real_car("valves")
    ecu = _Received(EcuConfig(controller="fblpid", vehicle_speed="estimated"))
    wait_ns = 100 * MS
    series = StopSeries(plant_cfg, 1, 1_000_000_000, wait_ns, CODEC)
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", series)
    sim.add_node("ecu", ecu)
    sim.run(until_ns=wait_ns + 50 * MS)
    running = series.running
    assert running is not None and not series.readiness.ready(wait_ns)
    period_ns = series.wheel_speed_period_ns
    at_start = {
        name: [s for t, n, s in ecu.received if n == name and 0 <= t - wait_ns < period_ns]
        for name in ("WHEEL_SPEED", "LONG_ACCEL")
    }
    assert [len(frames) for frames in at_start.values()] == [1, 1], at_start
    assert float(at_start["WHEEL_SPEED"][0]["WheelSpeed"]) > 0.0  # the stop's, at speed
    estimate = ecu.speed_estimate
    assert estimate is not None and estimate.speed_m_s > 0.9 * plant_cfg.initial_speed_m_s
    parked_offsets = [offset for t, offset in ecu.offsets if t < wait_ns]
    assert parked_offsets[-1] > 0.0  # learning the sensor's bias while parked
    assert estimate.bias_m_s2 == parked_offsets[-1]
