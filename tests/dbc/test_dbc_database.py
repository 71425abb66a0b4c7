"""The DBC itself: strict loading, ids, periods, E2E declarations, ranges, value tables."""

from __future__ import annotations

import subprocess
import sys
from importlib import resources

import cantools
import pytest
from cantools.database.can import Database

import dbc
from dbc import e2e

PROTECTED = [
    "WHEEL_SPEED",
    "BRAKE_DEMAND",
    "BRAKE_PRESSURE_CMD",
    "ECU_STATUS",
    "LONG_ACCEL",
    "ECU_SPEED_ESTIMATE",
]
# AUTOSAR SecOC Profile 1: a truncated freshness value and MAC after the authentic bytes 0..3.
SECURED = ["BRAKE_DEMAND", "BRAKE_PRESSURE_CMD"]
CYCLE_TIMES_MS = {
    "WHEEL_SPEED": 10,
    "BRAKE_DEMAND": 20,
    "BRAKE_PRESSURE_CMD": 10,  # nominal, for supervision: it is event-sent
    "ECU_STATUS": 100,
    "PLANT_STATE": 10,
    "LONG_ACCEL": 10,
    "ECU_SPEED_ESTIMATE": 10,  # nominal: one per estimator step, i.e. per WHEEL_SPEED
}
SIGNALS = {
    "WHEEL_SPEED": {"WheelSpeed", "VehicleSpeed", "WheelSpeedValid", "VehicleSpeedValid"},
    "BRAKE_DEMAND": {"DriverPressure", "PedalPressed"},
    "BRAKE_PRESSURE_CMD": {"PressureCmd", "AbsActive", "PressureCmdInvalid"},
    "ECU_STATUS": {
        "EcuState",
        "Controller",
        "FaultRxTimeout",
        "FaultCrc",
        "FaultCounter",
        "FaultRange",
        "RejectedFrames",
        "SlipEstimate",
        "AuthFailures",
        "FaultSinceLastStatus",
    },
    "PLANT_STATE": {"TrueSlip", "BrakeTorque", "Distance", "RoadMu", "TrueVehicleSpeed"},
    "LONG_ACCEL": {"LongAccel", "LongAccelValid"},
    "ECU_SPEED_ESTIMATE": {
        "ReferenceSpeed",
        "ReferenceSpeedValid",
        "WheelUsed",
        "AccelOffset",
        "ExtrapolationTime",
        "SampleCounter",
    },
}
# Plant envelope: 300 km/h at r = 0.3 m.
V_MAX_M_S = 300 / 3.6
OMEGA_MAX_RAD_S = V_MAX_M_S / 0.3
# (signal, must cover low, must cover high, resolution)
ENVELOPE = [
    ("WHEEL_SPEED", "WheelSpeed", 0.0, OMEGA_MAX_RAD_S, 0.01),
    ("WHEEL_SPEED", "VehicleSpeed", 0.0, V_MAX_M_S, 0.01),
    ("BRAKE_DEMAND", "DriverPressure", 0.0, 200.0, 0.01),
    ("BRAKE_PRESSURE_CMD", "PressureCmd", 0.0, 200.0, 0.01),
    ("ECU_STATUS", "SlipEstimate", -1.0, 1.0, 0.0001),
    ("ECU_STATUS", "RejectedFrames", 0, 65535, 1),
    ("PLANT_STATE", "TrueSlip", -1.0, 1.0, 0.0005),
    ("PLANT_STATE", "BrakeTorque", 0.0, 1200.0, 1),
    ("PLANT_STATE", "RoadMu", 0.0, 1.2, 0.01),
    ("PLANT_STATE", "Distance", 0.0, 10_000.0, 0.01),
    ("PLANT_STATE", "TrueVehicleSpeed", 0.0, V_MAX_M_S, 0.01),
    # A ±2 g longitudinal accelerometer at about 1 mg.
    ("LONG_ACCEL", "LongAccel", -2 * 9.81, 2 * 9.81, 0.01),
    ("ECU_SPEED_ESTIMATE", "ReferenceSpeed", 0.0, V_MAX_M_S, 0.01),
    ("ECU_SPEED_ESTIMATE", "AccelOffset", -2.0, 2.0, 0.001),
]


@pytest.fixture(scope="module")
def db() -> Database:
    return dbc.load_database()


def test_dbc_loads_strictly_from_package_data() -> None:
    text = resources.files("dbc").joinpath("brake.dbc").read_text(encoding="utf-8")
    database = cantools.database.load_string(text, database_format="dbc", strict=True)
    assert {m.name for m in database.messages} == set(SIGNALS)


def test_load_database_is_cached() -> None:
    assert dbc.load_database() is dbc.load_database()


def test_nodes(db: Database) -> None:
    assert {node.name for node in db.nodes} >= {"PLANT", "ECU"}
    senders = {m.name: m.senders for m in db.messages}
    assert senders["BRAKE_PRESSURE_CMD"] == ["ECU"]
    assert senders["ECU_STATUS"] == senders["ECU_SPEED_ESTIMATE"] == ["ECU"]
    assert senders["WHEEL_SPEED"] == senders["BRAKE_DEMAND"] == senders["PLANT_STATE"] == ["PLANT"]
    assert senders["LONG_ACCEL"] == ["PLANT"]


def test_ids_unique_standard_and_classic(db: Database) -> None:
    ids = [m.frame_id for m in db.messages]
    assert len(ids) == len(set(ids))
    for message in db.messages:
        assert not message.is_extended_frame and 0 <= message.frame_id <= 0x7FF
        assert message.length == 8 and not message.is_fd


def test_arbitration_priority(db: Database) -> None:
    # Lower id wins arbitration: command, then sensors (the acceleration before the wheel
    # speed it is fused with), then status and diagnostics, then logging.
    order = [
        "BRAKE_PRESSURE_CMD",
        "LONG_ACCEL",
        "WHEEL_SPEED",
        "BRAKE_DEMAND",
        "ECU_STATUS",
        "ECU_SPEED_ESTIMATE",
        "PLANT_STATE",
    ]
    ids = [db.get_message_by_name(name).frame_id for name in order]
    assert ids == sorted(ids)


def test_signal_names_are_the_contract(db: Database) -> None:
    for name, expected in SIGNALS.items():
        message = db.get_message_by_name(name)
        e2e_signals = {f"{name}_CRC", f"{name}_Counter"} if name in PROTECTED else set()
        secoc_signals = {f"{name}_Freshness", f"{name}_MAC"} if name in SECURED else set()
        assert {s.name for s in message.signals} == expected | e2e_signals | secoc_signals


def test_all_signals_little_endian_but_the_macs(db: Database) -> None:
    # A SecOC MAC is big-endian so that its value reads as the CMAC's bytes in order.
    for message in db.messages:
        for signal in message.signals:
            is_mac = message.name in SECURED and signal.name == f"{message.name}_MAC"
            assert signal.byte_order == ("big_endian" if is_mac else "little_endian"), signal.name


@pytest.mark.parametrize(("name", "cycle_time_ms"), CYCLE_TIMES_MS.items())
def test_every_message_has_its_cycle_time(db: Database, name: str, cycle_time_ms: int) -> None:
    message = db.get_message_by_name(name)
    assert message.cycle_time == cycle_time_ms
    assert dbc.Codec(db).period_ns(name) == cycle_time_ms * 1_000_000


def test_send_types(db: Database) -> None:
    sends = {m.name: m.send_type for m in db.messages}
    assert sends.pop("BRAKE_PRESSURE_CMD") == "Event"
    assert sends.pop("ECU_SPEED_ESTIMATE") == "Event"
    assert set(sends.values()) == {"Cyclic"}


@pytest.mark.parametrize("name", PROTECTED)
def test_protected_messages_declare_counter_crc_and_data_id(db: Database, name: str) -> None:
    message = db.get_message_by_name(name)
    spec = e2e.spec_for(db, message)
    assert spec is not None
    assert message.dbc is not None and "E2E_DataID" in message.dbc.attributes
    assert spec.data_id == message.dbc.attributes["E2E_DataID"].value
    crc = message.get_signal_by_name(f"{name}_CRC")
    counter = message.get_signal_by_name(f"{name}_Counter")
    assert (crc.start, crc.length) == (0, 8)  # byte 0
    assert (counter.start, counter.length) == (8, 4)  # low nibble of byte 1
    assert spec.counter_modulus == 15  # Profile 1: 0..14, 15 invalid


def test_data_ids_unique_and_plant_state_unprotected(db: Database) -> None:
    specs = {m.name: e2e.spec_for(db, m) for m in db.messages}
    assert specs.pop("PLANT_STATE") is None
    data_ids = [spec.data_id for spec in specs.values() if spec is not None]
    assert len(data_ids) == len(set(data_ids)) == len(PROTECTED)


@pytest.mark.parametrize(("message_name", "signal_name", "low", "high", "step"), ENVELOPE)
def test_ranges_cover_envelope_at_resolution(
    db: Database, message_name: str, signal_name: str, low: float, high: float, step: float
) -> None:
    signal = db.get_message_by_name(message_name).get_signal_by_name(signal_name)
    assert signal.scale == pytest.approx(step)
    assert signal.minimum is not None and signal.maximum is not None
    assert signal.minimum <= low and signal.maximum >= high
    # The declared range must be representable, so that strict encode never wraps.
    raw_low = -(1 << (signal.length - 1)) if signal.is_signed else 0
    raw_high = (1 << (signal.length - 1)) - 1 if signal.is_signed else (1 << signal.length) - 1
    assert raw_low * signal.scale <= signal.minimum + 1e-9
    assert raw_high * signal.scale >= signal.maximum - 1e-9


def test_value_tables(db: Database) -> None:
    status = db.get_message_by_name("ECU_STATUS")
    state = status.get_signal_by_name("EcuState").choices
    controller = status.get_signal_by_name("Controller").choices
    assert state is not None and controller is not None
    assert [str(v) for v in state.values()] == ["INIT", "STANDBY", "ACTIVE", "FAULT"]
    assert [str(v) for v in controller.values()] == ["NONE", "FBL", "FBLPID", "PI", "RULE"]


def test_start_values(db: Database) -> None:
    status = db.get_message_by_name("ECU_STATUS")
    assert status.get_signal_by_name("EcuState").raw_initial == 0  # INIT
    assert status.get_signal_by_name("Controller").raw_initial == 0  # NONE
    command = db.get_message_by_name("BRAKE_PRESSURE_CMD")
    assert command.get_signal_by_name("PressureCmd").raw_initial == 0


def test_cantools_cli_dump_and_decode() -> None:
    path = str(resources.files("dbc").joinpath("brake.dbc"))
    dump = subprocess.run(
        [sys.executable, "-m", "cantools", "dump", path], capture_output=True, text=True
    )
    assert dump.returncode == 0 and "ECU_STATUS" in dump.stdout
    frame = dbc.Codec().encode(
        "WHEEL_SPEED",
        {"WheelSpeed": 100.0, "VehicleSpeed": 30.0, "WheelSpeedValid": 1, "VehicleSpeedValid": 1},
        counter=3,
    )
    line = f"(0.000000) vcan0 {frame.arbitration_id:03X}#{frame.data.hex().upper()}\n"
    decoded = subprocess.run(
        [sys.executable, "-m", "cantools", "decode", "--single-line", path],
        input=line,
        capture_output=True,
        text=True,
    )
    assert decoded.returncode == 0
    assert "WheelSpeed: 100.0 rad/s" in decoded.stdout
    assert "WHEEL_SPEED_Counter: 3" in decoded.stdout
