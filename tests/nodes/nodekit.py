"""Frame builders shared by the node tests (synthetic frames, exact times)."""

from __future__ import annotations

from dataclasses import dataclass, field

import e2e.p01

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.control import Command, Measurement

MS = 1_000_000
CODEC = Codec()


def wheel_speed(
    counter: int, omega: float = 70.0, v: float = 22.0, wvalid: int = 1, vvalid: int = 1
) -> Frame:
    signals = {"WheelSpeed": omega, "VehicleSpeed": v}
    signals |= {"WheelSpeedValid": wvalid, "VehicleSpeedValid": vvalid}
    return CODEC.encode("WHEEL_SPEED", signals, counter)


def brake_demand(counter: int, pressure: float = 150.0) -> Frame:
    signals = {"DriverPressure": pressure, "PedalPressed": int(pressure > 0)}
    return CODEC.encode("BRAKE_DEMAND", signals, counter)


def command(counter: int, pressure: float = 50.0, active: int = 1, valid: int = 1) -> Frame:
    signals = {"PressureCmd": pressure, "AbsActive": active, "PressureCmdInvalid": 1 - valid}
    return CODEC.encode("BRAKE_PRESSURE_CMD", signals, counter)


def corrupt(frame: Frame) -> Frame:
    """Flip a payload bit (byte 2): the CRC no longer matches."""
    data = bytearray(frame.data)
    data[2] ^= 0x01
    return Frame(frame.arbitration_id, bytes(data), frame.is_extended_id)


def out_of_range(name: str, signals: dict[str, float], counter: int) -> Frame:
    """A correctly protected frame whose raw value decodes outside the DBC range."""
    message = CODEC.database.get_message_by_name(name)
    spec = CODEC.e2e_spec(name)
    assert spec is not None
    payload = bytearray(
        message.encode({**signals, spec.counter_signal: counter, spec.crc_signal: 0}, strict=False)
    )
    e2e.p01.e2e_p01_protect(
        payload, message.dbc.attributes["E2E_DataID"].value, increment_counter=False
    )
    return Frame(message.frame_id, bytes(payload))


@dataclass
class Recorder:
    """A fake controller: records what it is given; ABS engaged while ``active``."""

    active: bool = False
    calls: list[tuple[Measurement, float]] = field(default_factory=list)

    def initial_state(self) -> int:
        return 0

    def step(self, state: int, measurement: Measurement, dt_s: float) -> tuple[int, Command]:
        self.calls.append((measurement, dt_s))
        pressure = 42.0 if self.active else measurement.driver_pressure_bar
        return state + 1, Command(pressure, 10 * pressure, self.active, 0.125)
