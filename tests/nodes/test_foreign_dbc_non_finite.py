"""A DBC of the user's own (``--dbc``) may give a signal no range, make it an IEEE float or
scale it far: a frame can then decode to ±inf. No such value is a measurement, so it is a
counted ``range`` rejection, as NaN always was, never a speed the ECU controls on (an inf
WheelSpeed decoded, was accepted and had the ACTIVE ECU command 0 bar)."""

from __future__ import annotations

import math
import struct
from pathlib import Path

import pytest

from dbc import e2e
from dbc.codec import Codec
from dbc.errors import RangeError
from dbc.frame import Frame
from ecu.node import EcuNode
from ecu.supervision import Reason
from tools.nodes.config import load_codec

ROOT = Path(__file__).resolve().parents[2]
SHIPPED = (ROOT / "dbc" / "brake.dbc").read_text(encoding="utf-8")
WHEEL_SPEED = " SG_ WheelSpeed : 16|16@1+ (0.01,0) [0|400]"
MS = 1_000_000


def _dbc(tmp_path: Path, wheel_speed: str, extra: str = "") -> Codec:
    assert WHEEL_SPEED in SHIPPED
    text = SHIPPED.replace(WHEEL_SPEED, wheel_speed)
    if "16|32" in wheel_speed:  # VehicleSpeed moves out of the float's way
        text = text.replace(" SG_ VehicleSpeed : 32|16@1+", " SG_ VehicleSpeed : 48|16@1+")
    path = tmp_path / "own.dbc"
    path.write_text(text + extra, encoding="utf-8")
    return load_codec(str(path))


@pytest.fixture
def float_codec(tmp_path: Path) -> Codec:
    """WheelSpeed an IEEE float32 with no range ([0|0])."""
    return _dbc(
        tmp_path, " SG_ WheelSpeed : 16|32@1- (1,0) [0|0]", "SIG_VALTYPE_ 176 WheelSpeed : 1;\n"
    )


def _wheel_speed(codec: Codec, counter: int, raw: bytes) -> Frame:
    """A WHEEL_SPEED with valid E2E whose WheelSpeed bytes (2 on) are ``raw``."""
    signals = {"WheelSpeedValid": 1, "VehicleSpeedValid": 1, "WheelSpeed": 60.0}
    frame = codec.encode("WHEEL_SPEED", {**signals, "VehicleSpeed": 22.0}, counter)
    data = bytearray(frame.data)
    data[2 : 2 + len(raw)] = raw
    spec = codec.e2e_spec("WHEEL_SPEED")
    assert spec is not None
    e2e.protect(spec, data)
    return Frame(frame.arbitration_id, bytes(data))


@pytest.mark.parametrize("value", [math.inf, -math.inf, math.nan])
def test_a_non_finite_float_signal_is_a_range_error(float_codec: Codec, value: float) -> None:
    assert float_codec.decode(_wheel_speed(float_codec, 0, struct.pack("<f", 61.5)))
    with pytest.raises(RangeError):
        float_codec.decode(_wheel_speed(float_codec, 0, struct.pack("<f", value)))


def test_the_ecu_counts_an_inf_wheel_speed_and_never_controls_on_it(float_codec: Codec) -> None:
    # A braking driver and 60 rad/s for 0.3 s, then inf: every inf frame is rejected, the
    # input times out and the ECU hands the brake back to the driver (150 bar, AbsActive 0).
    ecu = EcuNode(codec=float_codec)
    cmd_id = float_codec.frame_id("BRAKE_PRESSURE_CMD")
    last: dict[str, object] = {}
    for k in range(60):
        t = (k + 1) * 10 * MS
        demand = {"PedalPressed": 1, "DriverPressure": 150.0}
        ecu.on_frame(float_codec.encode("BRAKE_DEMAND", demand, k % 15), t)
        speed = struct.pack("<f", 60.0 if k < 30 else math.inf)
        out = ecu.on_frame(_wheel_speed(float_codec, k % 15, speed), t + 1000)
        while (due := ecu.next_deadline_ns()) is not None and due < t + 10 * MS:
            out += ecu.on_tick(due)  # the input timeout's FAULT and its commands
        commands = [f for f in out if f.arbitration_id == cmd_id]
        if commands:
            last = dict(float_codec.decode(commands[-1]).signals)
        if k == 29:
            assert last["AbsActive"] == 1 and ecu.rejected[Reason.RANGE] == 0
    assert ecu.rejected[Reason.RANGE] == 30
    assert last["AbsActive"] == 0 and last["PressureCmd"] == 150.0


def test_a_scaling_that_overflows_to_inf_is_a_range_error(tmp_path: Path) -> None:
    # 65535 × 1e305 is beyond the largest float: the raw maximum decodes to inf.
    codec = _dbc(tmp_path, " SG_ WheelSpeed : 16|16@1+ (1e305,0) [0|0]")
    assert codec.decode(_wheel_speed(codec, 0, (1).to_bytes(2, "little")))
    with pytest.raises(RangeError):
        codec.decode(_wheel_speed(codec, 0, (65535).to_bytes(2, "little")))
