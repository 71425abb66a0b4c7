"""AUTOSAR SecOC Profile 1 on the wire: layout from the DBC, golden frames, freshness rules.

The expected frames are computed here from the stated layout with ``cryptography``'s CMAC
directly (not through :mod:`dbc.secoc`): a layout error in the code under test fails them.
"""

from __future__ import annotations

from pathlib import Path

import cantools
import pytest
from cryptography.hazmat.primitives.ciphers import algorithms
from cryptography.hazmat.primitives.cmac import CMAC

import dbc
from dbc import secoc
from dbc.frame import Frame
from dbc.secoc import FreshnessReceiver, FreshnessTransmitter, reconstruct_freshness

CODEC = dbc.Codec()
DBC_PATH = Path(__file__).resolve().parents[2] / "dbc" / "brake.dbc"
KEY = bytes.fromhex("000102030405060708090a0b0c0d0e0f")
WINDOW_NS = secoc.RESYNC_WINDOW_NS
OTHER_KEY = bytes.fromhex("f0e0d0c0b0a090807060504030201000")
SECURED = ("BRAKE_PRESSURE_CMD", "BRAKE_DEMAND")
SIGNALS = {
    "BRAKE_PRESSURE_CMD": {"PressureCmd": 123.45, "AbsActive": 1, "PressureCmdInvalid": 0},
    "BRAKE_DEMAND": {"DriverPressure": 80.0, "PedalPressed": 1},
}


def cmac(key: bytes, data: bytes) -> bytes:
    mac = CMAC(algorithms.AES(key))
    mac.update(data)
    return mac.finalize()


def dbc_attribute(name: str, attribute: str) -> int:
    """A message attribute read by cantools alone (independent of dbc.secoc.spec_for)."""
    message = CODEC.database.get_message_by_name(name)
    assert message.dbc is not None
    return int(message.dbc.attributes[attribute].value)


def transmitter(name: str, key: bytes = KEY, latest: int = 0) -> FreshnessTransmitter:
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    return FreshnessTransmitter(spec, key, latest)


def receiver(name: str, key: bytes = KEY, latest: int = 0) -> FreshnessReceiver:
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    return FreshnessReceiver(spec, key, latest)


def test_cryptography_cmac_is_aes_cmac() -> None:
    # RFC 4493 example 1 (empty message): the primitive the layout is built on.
    key = bytes.fromhex("2b7e151628aed2a6abf7158809cf4f3c")
    assert cmac(key, b"").hex() == "bb1d6929e95937287fa37d129b756746"


@pytest.mark.parametrize("name", SECURED)
def test_dbc_declares_profile_1(name: str) -> None:
    assert dbc_attribute(name, "SecOC_FreshnessBits") == 8
    assert dbc_attribute(name, "SecOC_AuthenticatorBits") == 24
    assert dbc_attribute(name, "E2E_DataLength") == 4
    spec = CODEC.secoc_spec(name)
    assert spec is not None
    assert (spec.authentic_length, spec.mac_offset, spec.length) == (4, 5, 8)
    assert spec.data_id == dbc_attribute(name, "SecOC_DataID")


def test_data_ids_distinct_and_others_not_secured() -> None:
    ids = {dbc_attribute(name, "SecOC_DataID") for name in SECURED}
    assert len(ids) == len(SECURED)
    others = {m.name for m in CODEC.database.messages} - set(SECURED)
    assert all(CODEC.secoc_spec(name) is None for name in others)


@pytest.mark.parametrize("name", SECURED)
@pytest.mark.parametrize("freshness", [1, 2, 255, 256, 257, 0x0123_4567_89AB_CDEF])
def test_golden_secured_frame(name: str, freshness: int) -> None:
    plain = CODEC.encode(name, SIGNALS[name], 7)
    assert plain.data[4:] == bytes(4)  # without a key the SecOC fields are 0
    secured = transmitter(name, latest=freshness - 1).secure(plain)
    assert secured is not None
    pdu = plain.data[:4]  # E2E CRC and counter already written
    data_id = dbc_attribute(name, "SecOC_DataID")
    authenticated = data_id.to_bytes(2, "big") + pdu + freshness.to_bytes(8, "big")
    expected = pdu + bytes([freshness & 0xFF]) + cmac(KEY, authenticated)[:3]
    assert secured == Frame(plain.arbitration_id, expected)
    # Any DBC tool reads the fields: the freshness byte, the MAC as the CMAC's first 3 bytes.
    decoded = cantools.database.load_file(str(DBC_PATH)).decode_message(
        plain.arbitration_id, secured.data
    )
    assert decoded[f"{name}_Freshness"] == freshness & 0xFF
    assert decoded[f"{name}_MAC"] == int.from_bytes(cmac(KEY, authenticated)[:3], "big")
    # The E2E CRC covers the authentic part only: the secured frame still decodes.
    assert CODEC.decode(secured).signals == CODEC.decode(plain).signals


def test_a_new_key_starts_at_0_and_the_first_frame_carries_1() -> None:
    tx, rx = transmitter("BRAKE_DEMAND"), receiver("BRAKE_DEMAND")
    frame = tx.secure(CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], 0))
    assert frame is not None and frame.data[4] == 1 and tx.latest == 1
    assert rx.accept(frame.data, 0) and rx.latest == 1


@pytest.mark.parametrize(
    ("latest", "truncated", "expected"),
    [
        (0x1FE, 0xFF, 0x1FF),  # next value, same upper part
        (0x1FF, 0x00, 0x200),  # the low byte wraps: upper part + 1
        (0x1FF, 0x01, 0x201),  # wrap with one frame lost
        (0x1FF, 0xFF, 0x2FF),  # equal low byte: never the same value again
        (0x100, 0x00, 0x200),
        (0x0, 0x01, 0x1),
        (0x12_34FE, 0x10, 0x12_3510),
    ],
)
def test_freshness_reconstruction(latest: int, truncated: int, expected: int) -> None:
    assert reconstruct_freshness(latest, truncated, 8) == expected
    assert reconstruct_freshness(latest, truncated, 8) > latest


def test_every_frame_across_low_byte_wraps_is_accepted() -> None:
    tx, rx = (
        transmitter("BRAKE_PRESSURE_CMD", latest=250),
        receiver("BRAKE_PRESSURE_CMD", latest=250),
    )
    for counter in range(700):
        frame = tx.secure(
            CODEC.encode("BRAKE_PRESSURE_CMD", SIGNALS["BRAKE_PRESSURE_CMD"], counter)
        )
        assert frame is not None
        assert rx.accept(frame.data, 0)
        assert rx.latest == tx.latest
    assert rx.latest == 950  # past three wraps of the low byte


def test_lost_frames_below_a_wrap_are_tolerated() -> None:
    tx, rx = transmitter("BRAKE_DEMAND"), receiver("BRAKE_DEMAND")
    for lost in (1, 17, 200, 255):
        for _ in range(lost):
            tx.secure(CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], 0))
        frame = tx.secure(CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], 0))
        assert frame is not None and rx.accept(frame.data, 0) and rx.latest == tx.latest


def test_replay_at_every_age_is_rejected_and_changes_nothing() -> None:
    tx, rx = transmitter("BRAKE_DEMAND"), receiver("BRAKE_DEMAND")
    sent = []
    for counter in range(600):
        frame = tx.secure(CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], counter))
        assert frame is not None and rx.accept(frame.data, 0)
        sent.append(frame)
    for age in range(1, 301):  # age 1: the latest frame again
        replayed = sent[-age]
        assert rx.verify(replayed.data, 0) is None, age
        assert not rx.accept(replayed.data, 0)
        assert rx.latest == 600
    assert rx.accepted == 600


def test_a_new_receiver_resynchronises_once_then_bridges_only_256() -> None:
    spec = CODEC.secoc_spec("BRAKE_PRESSURE_CMD")
    assert spec is not None
    plain = CODEC.encode("BRAKE_PRESSURE_CMD", SIGNALS["BRAKE_PRESSURE_CMD"], 0)
    # The transmitter ran on while the receiver was away: 5000 values (beyond 256).
    tx = FreshnessTransmitter(spec, KEY, latest=5000)
    rx = receiver("BRAKE_PRESSURE_CMD")
    assert not rx.synchronised
    frame = tx.secure(plain)
    assert frame is not None and rx.accept(frame.data, 0) and rx.latest == 5001
    assert rx.synchronised
    # Synchronised: a gap of 300 frames (more than one low-byte period) is no longer bridged.
    tx.latest += 300
    frame = tx.secure(plain)
    assert frame is not None and not rx.accept(frame.data, 0) and rx.latest == 5001


def test_resynchronisation_is_bounded_and_never_accepts_a_replay() -> None:
    spec = CODEC.secoc_spec("BRAKE_DEMAND")
    assert spec is not None
    plain = CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], 0)
    old = [FreshnessTransmitter(spec, KEY, latest=v).secure(plain) for v in range(0, 900, 7)]
    # A restarted receiver (latest from its state file, not yet synchronised).
    rx = FreshnessReceiver(spec, KEY, latest=900)
    # Each frame a window after the last: every one finds the resynchronisation budget whole.
    assert all(
        f is not None and rx.verify(f.data, i * WINDOW_NS) is None for i, f in enumerate(old)
    )
    reach = secoc.RESYNC_ATTEMPTS * 256
    beyond = FreshnessTransmitter(spec, KEY, latest=900 + reach + 256).secure(plain)
    within = FreshnessTransmitter(spec, KEY, latest=900 + reach).secure(plain)
    assert beyond is not None and rx.verify(beyond.data, len(old) * WINDOW_NS) is None
    assert not rx.search_refused
    assert within is not None and rx.verify(within.data, (len(old) + 1) * WINDOW_NS) == 901 + reach


def test_wrong_key_forged_mac_and_altered_pdu_are_rejected() -> None:
    plain = CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], 1)
    rx = receiver("BRAKE_DEMAND")
    other = transmitter("BRAKE_DEMAND", key=OTHER_KEY).secure(plain)
    assert other is not None and not rx.accept(other.data, 0)
    assert not rx.accept(plain.data, WINDOW_NS)  # unauthenticated: fields 0
    genuine = transmitter("BRAKE_DEMAND").secure(plain)
    assert genuine is not None
    for index in range(8):
        altered = bytearray(genuine.data)
        altered[index] ^= 0x01
        assert rx.verify(bytes(altered), (2 + index) * WINDOW_NS) is None, index
        assert not rx.search_refused, index  # searched: refused for its MAC, not unsearched
    assert rx.latest == 0 and rx.accepted == 0
    assert rx.accept(genuine.data, 10 * WINDOW_NS)


def test_transmitter_never_passes_its_limit() -> None:
    spec = CODEC.secoc_spec("BRAKE_DEMAND")
    assert spec is not None
    tx = FreshnessTransmitter(spec, KEY, latest=10, limit=12)
    plain = CODEC.encode("BRAKE_DEMAND", SIGNALS["BRAKE_DEMAND"], 0)
    assert [f is not None for f in (tx.secure(plain) for _ in range(4))] == [1, 1, 0, 0]
    assert tx.latest == 12 and tx.exhausted == 2
    tx.limit = 13
    frame = tx.secure(plain)
    assert frame is not None and frame.data[4] == 13


def test_a_bad_key_is_refused() -> None:
    with pytest.raises(ValueError, match="16 bytes"):
        secoc.SecOcContext(b"short")


def test_inconsistent_dbc_is_refused() -> None:
    text = DBC_PATH.read_text(encoding="utf-8")
    # The E2E CRC must cover exactly the authentic PDU.
    bad = text.replace('BA_ "E2E_DataLength" BO_ 192 4;', 'BA_ "E2E_DataLength" BO_ 192 8;')
    assert bad != text
    with pytest.raises(dbc.DatabaseError, match="authentic"):
        dbc.Codec(cantools.database.load_string(bad, database_format="dbc", strict=True))
