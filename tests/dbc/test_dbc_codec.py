"""The codec: golden frames, round trip, strictness, E2E checking."""

from __future__ import annotations

import math
import pickle

import cantools
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import dbc
import dbc.frame
from dbc import e2e
from tests.helpers.e2e_reference import p01_crc

CODEC = dbc.Codec()

WHEEL = {"WheelSpeed": 100.0, "VehicleSpeed": 30.0, "WheelSpeedValid": 1, "VehicleSpeedValid": 1}

# (message, signals, counter, data id or None, expected bytes 1..7 or 0..7 when unprotected),
# bytes worked out by hand from the layout in brake.dbc (little-endian, raw = value / scale).
GOLDEN = [
    # counter 3 | WheelSpeedValid bit 12 | VehicleSpeedValid bit 13; 10000 = 0x2710; 3000 = 0x0BB8
    ("WHEEL_SPEED", WHEEL, 3, 0x1020, "33 10 27 b8 0b 00 00"),
    # counter 0 | PedalPressed bit 12; 8000 = 0x1F40
    (
        "BRAKE_DEMAND",
        {"DriverPressure": 80.0, "PedalPressed": 1},
        0,
        0x1030,
        "10 40 1f 00 00 00 00",
    ),
    # counter 14 | AbsActive bit 12 (PressureCmdInvalid bit 13 clear); 12050 = 0x2F12
    (
        "BRAKE_PRESSURE_CMD",
        {"PressureCmd": 120.5, "AbsActive": 1, "PressureCmdInvalid": 0},
        14,
        0x1010,
        "1e 12 2f 00 00 00 00",
    ),
    # counter 5 | ACTIVE=2 << 4; FBLPID=2 | FaultRxTimeout 0x10 | FaultCounter 0x40;
    # 300 = 0x012C; -1234 = 0xFB2E
    (
        "ECU_STATUS",
        {
            "EcuState": "ACTIVE",
            "Controller": "FBLPID",
            "FaultRxTimeout": 1,
            "FaultCrc": 0,
            "FaultCounter": 1,
            "FaultRange": 0,
            "RejectedFrames": 300,
            "SlipEstimate": -0.1234,
            "AuthFailures": 0,
            "FaultSinceLastStatus": 0,
        },
        5,
        0x1100,
        "25 52 2c 01 2e fb 00",
    ),
    # 400 | 1200 << 12 | 80 << 23 | 123456 << 30 | 8333 << 50, little-endian
    (
        "PLANT_STATE",
        {
            "TrueSlip": 0.2,
            "BrakeTorque": 1200,
            "RoadMu": 0.8,
            "Distance": 1234.56,
            "TrueVehicleSpeed": 83.33,
        },
        None,
        None,
        "90 01 4b 28 90 78 34 82",
    ),
]


# E2E_DataLength of the SecOC-secured messages: their CRC covers bytes 0..3 (the authentic PDU)
# only; the others' covers the whole message.
COVERED_BYTES = {"BRAKE_DEMAND": 4, "BRAKE_PRESSURE_CMD": 4}


@pytest.mark.parametrize(("name", "signals", "counter", "data_id", "payload"), GOLDEN)
def test_golden_frames(
    name: str,
    signals: dict[str, float | str],
    counter: int | None,
    data_id: int | None,
    payload: str,
) -> None:
    tail = bytes.fromhex(payload)
    covered = tail[: COVERED_BYTES.get(name, len(tail) + 1) - 1]
    expected = tail if data_id is None else bytes([p01_crc(data_id, covered)]) + tail
    frame = CODEC.encode(name, signals, counter)
    assert frame == dbc.Frame(CODEC.frame_id(name), expected)
    decoded = CODEC.decode(frame)
    assert decoded.name == name and decoded.counter == counter
    for signal_name, value in signals.items():
        expected_value = value if isinstance(value, str) else pytest.approx(value)
        assert decoded.signals[signal_name] == expected_value
    if data_id is not None:
        spec = CODEC.e2e_spec(name)
        assert spec is not None and spec.data_id == data_id
        # A tool holding nothing but the DBC file verifies the frame.
        database = cantools.database.load_file(_dbc_path())
        assert e2e.verify(database, frame.arbitration_id, expected)


def _dbc_path() -> str:
    from importlib import resources

    return str(resources.files("dbc").joinpath("brake.dbc"))


def _value_strategy(signal: cantools.database.can.Signal) -> st.SearchStrategy[float | int | str]:
    if signal.choices:
        return st.sampled_from([str(v) for v in signal.choices.values()])
    low, high = signal.minimum, signal.maximum
    if signal.scale == 1 and isinstance(signal.scale, int):
        return st.integers(int(low), int(high))
    return st.floats(low, high, allow_nan=False)


@pytest.mark.parametrize("name", [m.name for m in CODEC.database.messages])
def test_round_trip_within_half_a_step(name: str) -> None:
    message = CODEC.database.get_message_by_name(name)
    spec = CODEC.e2e_spec(name)
    hidden = set() if spec is None else {spec.crc_signal, spec.counter_signal}
    secured = CODEC.secoc_spec(name)
    if secured is not None:  # written by dbc.secoc, not the codec's inputs
        hidden |= {secured.freshness_signal, secured.mac_signal}
    signals = {s.name: s for s in message.signals if s.name not in hidden}
    counters = st.none() if spec is None else st.integers(-1000, 1000)

    @settings(max_examples=150, deadline=None)
    @given(st.fixed_dictionaries({n: _value_strategy(s) for n, s in signals.items()}), counters)
    def round_trip(values: dict[str, float | int | str], counter: int | None) -> None:
        decoded = CODEC.decode(CODEC.encode(name, values, counter))
        assert decoded.counter == (None if counter is None else counter % 15)
        for signal_name, value in values.items():
            got = decoded.signals[signal_name]
            if isinstance(value, str):
                assert got == value
            else:
                half_step = signals[signal_name].scale / 2
                assert abs(float(got) - value) <= half_step * (1 + 1e-9)

    round_trip()


def test_counter_wraps_at_15() -> None:
    # Profile 1: the alive counter runs 0..14; 15 is invalid and fails the library's check.
    assert CODEC.decode(CODEC.encode("WHEEL_SPEED", WHEEL, 14)).counter == 14
    assert CODEC.decode(CODEC.encode("WHEEL_SPEED", WHEEL, 15)).counter == 0
    assert CODEC.decode(CODEC.encode("WHEEL_SPEED", WHEEL, 17)).counter == 2


def test_counter_15_is_rejected() -> None:
    spec = CODEC.e2e_spec("WHEEL_SPEED")
    assert spec is not None
    raw = {"WHEEL_SPEED_CRC": 0, "WHEEL_SPEED_Counter": 15, "WheelSpeedValid": 1}
    raw |= {"VehicleSpeedValid": 1, "WheelSpeed": 100, "VehicleSpeed": 100}
    message = CODEC.database.get_message_by_name("WHEEL_SPEED")
    data = bytearray(message.encode(raw, scaling=False, strict=False))
    data[0] = p01_crc(spec.data_id, bytes(data[1:]))
    with pytest.raises(dbc.FrameError):
        CODEC.decode(dbc.Frame(message.frame_id, bytes(data)))


def test_wrong_crc_raises_crc_error() -> None:
    frame = CODEC.encode("WHEEL_SPEED", WHEEL, 3)
    for index in range(8):
        corrupt = bytearray(frame.data)
        corrupt[index] ^= 0x01
        with pytest.raises(dbc.CrcError):
            CODEC.decode(dbc.Frame(frame.arbitration_id, bytes(corrupt), frame.is_extended_id))
        assert not e2e.verify(CODEC.database, frame.arbitration_id, bytes(corrupt))


def test_masquerade_is_a_crc_error() -> None:
    # Same layout, other data id: a BRAKE_DEMAND payload sent under BRAKE_PRESSURE_CMD's id.
    demand = CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 80.0, "PedalPressed": 1}, 0)
    with pytest.raises(dbc.CrcError):
        CODEC.decode(dbc.Frame(CODEC.frame_id("BRAKE_PRESSURE_CMD"), demand.data))


@pytest.mark.parametrize("length", [0, 7, 9])
def test_wrong_length_raises_length_error(length: int) -> None:
    frame = CODEC.encode("WHEEL_SPEED", WHEEL, 3)
    data = (frame.data + b"\x00")[:length]
    with pytest.raises(dbc.LengthError):
        CODEC.decode(dbc.Frame(frame.arbitration_id, data))


def test_unknown_id_raises_unknown_id_error() -> None:
    with pytest.raises(dbc.UnknownIdError):
        CODEC.decode(dbc.Frame(0x7FF, bytes(8)))
    # The same number as a 29-bit id is another frame.
    with pytest.raises(dbc.UnknownIdError):
        CODEC.decode(dbc.Frame(CODEC.frame_id("WHEEL_SPEED"), bytes(8), is_extended_id=True))
    with pytest.raises(dbc.UnknownIdError):
        e2e.verify(CODEC.database, 0x7FF, bytes(8))


def _protected_raw(name: str, raw: dict[str, int]) -> dbc.Frame:
    """A correctly protected frame carrying raw values strict encode would refuse."""
    message = CODEC.database.get_message_by_name(name)
    spec = CODEC.e2e_spec(name)
    assert spec is not None
    data = bytearray(message.encode(raw, scaling=False, strict=False))
    e2e.protect(spec, data)
    return dbc.Frame(message.frame_id, bytes(data))


def test_decoded_value_out_of_range_raises_range_error() -> None:
    raw = {"WHEEL_SPEED_CRC": 0, "WHEEL_SPEED_Counter": 0, "WheelSpeedValid": 1}
    raw |= {"VehicleSpeedValid": 1, "WheelSpeed": 0xFFFF, "VehicleSpeed": 100}
    with pytest.raises(dbc.RangeError):
        CODEC.decode(_protected_raw("WHEEL_SPEED", raw))


def test_value_outside_value_table_raises_range_error() -> None:
    raw = {name: 0 for name in CODEC._lookup("ECU_STATUS").inputs}
    raw |= {"ECU_STATUS_CRC": 0, "ECU_STATUS_Counter": 0, "Controller": 7}  # 5 entries
    with pytest.raises(dbc.RangeError):
        CODEC.decode(_protected_raw("ECU_STATUS", raw))


@pytest.mark.parametrize(
    ("signals", "counter"),
    [
        (WHEEL | {"Bogus": 1}, 0),  # unknown signal
        ({k: v for k, v in WHEEL.items() if k != "VehicleSpeed"}, 0),  # missing signal
        (WHEEL | {"WheelSpeed": 400.02}, 0),  # above maximum
        (WHEEL | {"VehicleSpeed": -0.02}, 0),  # below minimum
        (WHEEL | {"WheelSpeed": math.nan}, 0),
        (WHEEL | {"WheelSpeed": math.inf}, 0),
        (WHEEL | {"WheelSpeed": "fast"}, 0),  # not a number, no value table
        (WHEEL | {"WHEEL_SPEED_CRC": 0}, 0),  # the codec writes the CRC itself
        (WHEEL, None),  # protected message needs a counter
        (WHEEL, 1.5),
    ],
)
def test_bad_encode_raises_encode_error(signals: dict[str, object], counter: object) -> None:
    with pytest.raises(dbc.EncodeError):
        CODEC.encode("WHEEL_SPEED", signals, counter)  # type: ignore[arg-type]


def test_bad_enum_name_and_unprotected_counter_raise_encode_error() -> None:
    status = dict(GOLDEN[3][1]) | {"EcuState": "BROKEN"}
    with pytest.raises(dbc.EncodeError):
        CODEC.encode("ECU_STATUS", status, 0)  # type: ignore[arg-type]
    with pytest.raises(dbc.EncodeError):
        CODEC.encode("PLANT_STATE", GOLDEN[4][1], 0)  # type: ignore[arg-type]


def test_unknown_message_name() -> None:
    with pytest.raises(dbc.UnknownMessageError):
        CODEC.encode("NOPE", {}, 0)
    with pytest.raises(dbc.UnknownMessageError):
        CODEC.frame_id("NOPE")
    assert isinstance(dbc.UnknownMessageError(), dbc.EncodeError)


def test_lookups() -> None:
    wheel_id = CODEC.frame_id("WHEEL_SPEED")
    assert CODEC.message_name(wheel_id) == "WHEEL_SPEED"
    assert CODEC.message_name(0x7FF) is None
    assert CODEC.period_ns("WHEEL_SPEED") == 10_000_000
    assert CODEC.is_protected("ECU_STATUS") and not CODEC.is_protected("PLANT_STATE")
    with pytest.raises(dbc.NotProtectedError):
        e2e.verify(CODEC.database, CODEC.frame_id("PLANT_STATE"), bytes(8))


def test_frame_and_decoded_are_values() -> None:
    frame = CODEC.encode("WHEEL_SPEED", WHEEL, 0)
    decoded = CODEC.decode(frame)
    # Slotted: no attribute besides the fields.
    for value in (frame, decoded):
        assert not hasattr(value, "__dict__")
        with pytest.raises(AttributeError):
            value.extra = 1  # type: ignore[attr-defined]
    if dbc.frame.__file__.endswith(".py"):
        pytest.skip("interpreted: the fields are Final for mypy, assignable at run time")
    with pytest.raises(AttributeError):
        frame.data = b""  # type: ignore[misc]
    with pytest.raises(AttributeError):
        decoded.counter = 1  # type: ignore[misc]


def test_frame_and_decoded_compare_hash_and_pickle_by_fields() -> None:
    frame = CODEC.encode("WHEEL_SPEED", WHEEL, 0)
    same = dbc.Frame(frame.arbitration_id, bytes(frame.data), False)
    assert frame == same and hash(frame) == hash(same) and repr(frame) == repr(same)
    assert repr(same) == f"Frame(arbitration_id=176, data={frame.data!r}, is_extended_id=False)"
    assert frame != dbc.Frame(frame.arbitration_id, frame.data, True)
    assert frame != (frame.arbitration_id, frame.data, False)
    assert pickle.loads(pickle.dumps(frame)) == frame
    decoded = CODEC.decode(frame)
    again = dbc.Decoded(decoded.name, dict(decoded.signals), decoded.counter)
    assert decoded == again and repr(decoded) == repr(again)
    assert decoded != dbc.Decoded(decoded.name, decoded.signals, None)
    assert pickle.loads(pickle.dumps(decoded)) == decoded
    with pytest.raises(TypeError):
        hash(decoded)  # its signals are a dict


@pytest.mark.parametrize(
    "fields",
    [(0x100, bytearray(2)), (0x100, memoryview(b"ab")), (0x100, b"", 1), (1.0, b""), ("1", b"")],
)
def test_frame_refuses_fields_of_other_types(fields: tuple[object, ...]) -> None:
    # The same refusal interpreted and compiled: a payload is bytes, the id flag a bool.
    with pytest.raises(TypeError):
        dbc.Frame(*fields)  # type: ignore[arg-type]


def test_error_family() -> None:
    for error in (dbc.UnknownIdError, dbc.LengthError, dbc.CrcError, dbc.RangeError):
        assert issubclass(error, dbc.FrameError) and issubclass(error, dbc.DbcError)
    assert issubclass(dbc.EncodeError, dbc.DbcError)


def test_misplaced_crc_is_a_database_error() -> None:
    with open(_dbc_path(), encoding="utf-8") as file:
        text = file.read()
    broken = text.replace("SG_ WHEEL_SPEED_Counter : 8|4@1+", "SG_ WHEEL_SPEED_Counter : 56|4@1+")
    database = cantools.database.load_string(broken, database_format="dbc")
    with pytest.raises(dbc.DatabaseError):
        dbc.Codec(database)
