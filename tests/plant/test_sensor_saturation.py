"""A measurement beyond its DBC range is sent at the range end and marked invalid, and counted:
never the range end marked valid (a speed the car is not doing, believed by the ECU)."""

from __future__ import annotations

from pathlib import Path

import cantools

from dbc.codec import Codec
from plant.config import PlantConfig
from plant.instruments import Instruments
from plant.node import PlantNode
from plant.sensors import SensorEncoder
from plant.vehicle import QuarterCar, State

SHIPPED = (Path(__file__).resolve().parents[2] / "dbc" / "brake.dbc").read_text(encoding="utf-8")


def _codec(old: str, new: str) -> Codec:
    line = next(x for x in SHIPPED.splitlines() if x.startswith(" SG_ VehicleSpeed : "))
    assert old in line
    text = SHIPPED.replace(line, line.replace(old, new))
    return Codec(cantools.database.load_string(text, database_format="dbc", strict=True))


def _state(v_m_s: float, omega_rad_s: float) -> State:
    return State(0.0, v_m_s, omega_rad_s, 0.0, 0.0)


def test_a_speed_above_the_range_is_sent_invalid_and_counted() -> None:
    codec = _codec("[0|120]", "[0|15]")
    car = QuarterCar()
    sensors = SensorEncoder(codec, car)
    signals = sensors.wheel_speed(_state(20.0, 60.0))
    assert signals["VehicleSpeed"] == 15.0 and signals["VehicleSpeedValid"] == 0
    assert signals["WheelSpeed"] == 60.0 and signals["WheelSpeedValid"] == 1
    assert sensors.saturated == {"WHEEL_SPEED.VehicleSpeed": 1}
    codec.encode("WHEEL_SPEED", signals, 0)  # what is sent encodes
    within = sensors.wheel_speed(_state(15.0, 50.0))
    assert within["VehicleSpeed"] == 15.0 and within["VehicleSpeedValid"] == 1
    assert sensors.saturated == {"WHEEL_SPEED.VehicleSpeed": 1}


def test_the_instruments_do_the_same() -> None:
    codec = _codec("[0|120]", "[0|15]")
    car = QuarterCar()
    config = PlantConfig(wheel_sensor="tone-wheel")
    instruments = Instruments(
        codec,
        car,
        car.initial_state(10.0),
        wheel_sensor=config.wheel_sensor,
        vehicle_speed=config.vehicle_speed,
        tone_wheel=config.tone_wheel,
        accelerometer=config.accelerometer,
        wheel_speed_period_s=0.01,
    )
    signals = instruments.wheel_speed(_state(20.0, 33.0))
    assert signals["VehicleSpeed"] == 15.0 and signals["VehicleSpeedValid"] == 0
    assert instruments.saturated == {"WHEEL_SPEED.VehicleSpeed": 1}


def test_a_stop_on_the_shipped_dbc_saturates_nothing() -> None:
    # The fastest start brake-plant takes (400 km/h): its wheel and car within the ranges.
    node = PlantNode(PlantConfig(initial_speed_m_s=400.0 / 3.6, max_duration_ns=200_000_000))
    t = 0
    while not node.finished:
        node.on_tick(t)
        t += 1_000_000
    assert node.saturated == {}
