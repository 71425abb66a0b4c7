"""E2E and SecOC attributes that the layout cannot honour are refused when the codec is built
(every user of the codec gets it): Profile 1's NIBBLE mode over signals, SecOC fields on a
message that is not secured."""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest

from dbc.codec import Codec
from dbc.errors import DatabaseError

SHIPPED = (Path(__file__).resolve().parents[2] / "dbc" / "brake.dbc").read_text(encoding="utf-8")


def _codec(text: str) -> Codec:
    assert text != SHIPPED
    return Codec(cantools.database.load_string(text, database_format="dbc", strict=True))


NIBBLE_WS = SHIPPED.replace(
    'BA_ "E2E_DataIDMode" BO_ 176 0;', 'BA_ "E2E_DataIDMode" BO_ 176 3;'
).replace('BA_ "E2E_DataID" BO_ 176 4128;', 'BA_ "E2E_DataID" BO_ 176 3872;')


def test_nibble_mode_over_signals_is_refused() -> None:
    with pytest.raises(DatabaseError) as caught:
        _codec(NIBBLE_WS)
    assert str(caught.value) == (
        "WHEEL_SPEED: E2E_DataIDMode NIBBLE writes the data id's bits 8-11 into bits 12-15, "
        "where its signals WheelSpeedValid, VehicleSpeedValid are"
    )


def test_nibble_mode_with_the_nibble_free_round_trips() -> None:
    # The validity bits moved to byte 6: bits 12-15 are the data id's nibble alone.
    moved = NIBBLE_WS.replace("WheelSpeedValid : 12|1@1+", "WheelSpeedValid : 48|1@1+").replace(
        "VehicleSpeedValid : 13|1@1+", "VehicleSpeedValid : 49|1@1+"
    )
    codec = _codec(moved)
    signals = {"WheelSpeedValid": 0, "VehicleSpeedValid": 1, "WheelSpeed": 50.0}
    signals["VehicleSpeed"] = 15.0
    frame = codec.encode("WHEEL_SPEED", signals, 3)
    assert frame.data[1] >> 4 == (3872 >> 8) & 0xF  # the nibble on the wire
    assert codec.decode(frame).signals == signals


def test_a_message_with_secoc_fields_but_no_authenticator_is_refused() -> None:
    text = SHIPPED.replace(
        'BA_ "SecOC_AuthenticatorBits" BO_ 192 24;', 'BA_ "SecOC_AuthenticatorBits" BO_ 192 0;'
    )
    with pytest.raises(DatabaseError) as caught:
        _codec(text)
    assert str(caught.value) == (
        "BRAKE_DEMAND: SecOC_AuthenticatorBits 0 (not secured), but it has the SecOC fields "
        "BRAKE_DEMAND_Freshness, BRAKE_DEMAND_MAC"
    )
