"""The two nodes exchanging frames with no bus reproduce the direct loop, and every frame of
that loop decodes with plain cantools and passes an independent E2E check (CRC-8 SAE J1850
computed here, data id read from the DBC).

Equivalence set-up: the direct loop samples at t = k * 10 ms with the driver's pressure of that
instant and applies the command at once. On the wire the ECU steps on each WHEEL_SPEED (every
10 ms, zero latency here) with the last BRAKE_DEMAND. To remove every difference but
quantisation, the pedal is hit 1 ns before the 20 ms sample and BRAKE_DEMAND is sent at that
instant (10 k ms - 1 ns): the ECU sees 150 bar from its step at 20 ms on, as the direct loop
does. Until the ECU's first ABS command the plant's de-energised modulator passes the driver's
own pressure (the direct loop applies the controller's hand-back command, 0 bar before the
pedal): the two differ over that 1 ns only, far below the tolerance.

Tolerance: the frame loop is compared (1) with a direct loop whose controller sees the same
DBC quantisation (measurements and command rounded to their 0.01 resolution): equal within
1e-6 m (only the integration grid differs: the plant node also cuts its steps at frame
instants); (2) with the plain direct loop: the difference must be no larger than the effect of
quantisation itself, |quantised - plain| (+1e-6 m), and that effect stays below 0.1 m.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import cantools
import pytest

from ecu.config import EcuConfig
from ecu.control import Command, Measurement, make_controller
from ecu.node import EcuNode
from plant.actuator import ActuatorParams
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode
from plant.vehicle import QuarterCar
from tests.helpers.frame_loop import SentFrame, run_stop
from tests.nodes.nodekit import MS
from tools.common.direct_loop import run_direct_loop

DBC_PATH = Path(__file__).resolve().parents[2] / "dbc" / "brake.dbc"
PEDAL_NS = 20 * MS - 1
PEDAL_S = PEDAL_NS / 1e9


def crc8_sae_j1850(data: bytes) -> int:
    """CRC-8, polynomial 0x1D; init/xor-out 0 as E2E Profile 1 chains Crc_CalculateCRC8."""
    crc = 0x00
    for byte in data:
        crc ^= byte
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1D) & 0xFF if crc & 0x80 else (crc << 1) & 0xFF
    return crc


def test_crc_routine_check_values() -> None:
    # AUTOSAR CRC8 (init 0xFF, xor-out 0xFF) check values, through the same register.
    def autosar(data: bytes) -> int:
        return crc8_sae_j1850(bytes([data[0] ^ 0xFF]) + data[1:]) ^ 0xFF if data else 0

    assert autosar(bytes(4)) == 0x59
    assert autosar(bytes([0xF2, 0x01, 0x83])) == 0x37
    assert autosar(b"\xff" * 4) == 0x74


class Quantised:
    """The controller seeing exactly what the DBC lets through (0.01 resolution each way)."""

    def __init__(self, inner: Any) -> None:
        self.inner = inner

    def initial_state(self) -> Any:
        return self.inner.initial_state()

    def step(self, state: Any, m: Measurement, dt_s: float) -> tuple[Any, Command]:
        def q(x: float) -> float:
            return round(x / 0.01) * 0.01

        m = Measurement(q(m.wheel_speed_rad_s), q(m.vehicle_speed_m_s), q(m.driver_pressure_bar))
        state, c = self.inner.step(state, m, dt_s)
        return state, Command(q(c.pressure_bar), c.torque_nm, c.abs_active, c.slip_estimate)


def frame_loop(controller: str, tau_s: float) -> tuple[PlantNode, list[SentFrame]]:
    plant = PlantNode(
        PlantConfig(
            actuator=ActuatorParams(time_constant_s=tau_s),
            driver=PanicStop(150.0, ramp_s=0.0, start_s=PEDAL_S),
            brake_demand_period_ns=10 * MS,
            brake_demand_phase_ns=PEDAL_NS - 10 * MS,
        )
    )
    ecu = EcuNode(EcuConfig(controller=controller, brake_demand_period_ns=10 * MS))
    frames: list[SentFrame] = []
    run_stop(plant, ecu, sink=frames.append)
    assert plant.finished and plant.stopping_distance_m is not None
    assert ecu.rejected_total == 0 and sum(plant.rejected.values()) == 0
    return plant, frames


def direct(controller: Any, tau_s: float) -> float:
    car = QuarterCar(actuator=ActuatorParams(time_constant_s=tau_s))
    result = run_direct_loop(
        controller, car, driver_pressure_bar=lambda t: 150.0 if t >= PEDAL_S else 0.0, dt_s=0.01
    )
    assert result.stopped
    return result.stopping_distance_m


@pytest.mark.parametrize("tau_s", [0.3, 0.03])
@pytest.mark.parametrize("controller", ["fbl", "fblpid"])
def test_frame_loop_reproduces_the_direct_loop(controller: str, tau_s: float) -> None:
    plant, _ = frame_loop(controller, tau_s)
    distance = plant.stopping_distance_m
    assert distance is not None
    plain = direct(make_controller(controller), tau_s)
    quantised = direct(Quantised(make_controller(controller)), tau_s)
    assert distance == pytest.approx(quantised, abs=1e-6)
    effect = abs(quantised - plain)
    assert effect < 0.1
    assert abs(distance - plain) <= effect + 1e-6


def test_every_frame_decodes_with_cantools_and_passes_e2e() -> None:
    _, frames = frame_loop("fblpid", 0.3)
    db = cantools.database.load_file(str(DBC_PATH))
    seen: dict[str, int] = {}
    counters: dict[str, int] = {}
    for sent in frames:
        frame = sent.frame
        message = db.get_message_by_frame_id(frame.arbitration_id)
        message.decode(frame.data, decode_choices=True, scaling=True)  # strict: raises if bad
        seen[message.name] = seen.get(message.name, 0) + 1
        if message.dbc.attributes["E2E_Profile"].value != 1:  # 1 = "P01" in the enum
            continue
        data_id = int(message.dbc.attributes["E2E_DataID"].value)
        # The CRC covers E2E_DataLength bytes (0 or unset: the whole message).
        length_attribute = message.dbc.attributes.get("E2E_DataLength")
        covered = int(length_attribute.value) if length_attribute else 0
        covered = covered or len(frame.data)
        crc = crc8_sae_j1850(bytes([data_id & 0xFF, data_id >> 8]) + frame.data[1:covered])
        assert frame.data[0] == crc, (message.name, frame.data.hex())
        counter = frame.data[1] & 0x0F
        if message.name in counters:
            modulus = int(message.get_signal_by_name(f"{message.name}_Counter").maximum) + 1
            assert counter == (counters[message.name] + 1) % modulus
        counters[message.name] = counter
    assert set(seen) == {
        "WHEEL_SPEED",
        "BRAKE_DEMAND",
        "PLANT_STATE",
        "BRAKE_PRESSURE_CMD",
        "ECU_STATUS",
    }
    assert seen["BRAKE_PRESSURE_CMD"] >= seen["WHEEL_SPEED"] - 2
