"""Frame durations from the real bit count with stuffing (vbus.frame_time)."""

import random

import pytest

from dbc import Frame
from vbus.errors import FrameFormatError
from vbus.frame_time import (
    count_frame_bits,
    crc15,
    frame_bits,
    frame_duration_ns,
    max_stuff_bits,
    stuff_bit_count,
    stuffed_region,
    unstuffed_bits,
)


def _stuff(bits: str) -> str:
    """Reference transmitter, bit by bit: a complement after five equal bits."""
    out = []
    run_bit, run = "", 0
    for b in bits:
        out.append(b)
        run = run + 1 if b == run_bit else 1
        run_bit = b
        if run == 5:
            stuff = "1" if b == "0" else "0"
            out.append(stuff)
            run_bit, run = stuff, 1
    return "".join(out)


def _destuff(bits: str) -> str:
    """Reference receiver: drop the bit after five equal bits (checking it is a complement)."""
    out = []
    run_bit, run, skip = "", 0, False
    for b in bits:
        if skip:
            assert b != run_bit, "stuff bit must be the complement"
            run_bit, run, skip = b, 1, False
            continue
        out.append(b)
        run = run + 1 if b == run_bit else 1
        run_bit = b
        skip = run == 5
    return "".join(out)


def _crc15_bits(bits: str) -> int:
    """Bitwise CRC-15 exactly as ISO 11898-1 describes the shift register."""
    crc = 0
    for b in bits:
        nxt = int(b) ^ ((crc >> 14) & 1)
        crc = (crc << 1) & 0x7FFF
        if nxt:
            crc ^= 0x4599
    return crc


def test_crc15_catalogue_check_value() -> None:
    assert crc15(b"123456789") == 0x059E


def test_unstuffed_lengths() -> None:
    for dlc in range(9):
        assert unstuffed_bits(dlc) == 47 + 8 * dlc  # 44 + 8n frame + 3 intermission
        assert unstuffed_bits(dlc, extended=True) == 67 + 8 * dlc
    assert max_stuff_bits(8) == 24  # floor((34 + 64 - 1) / 4)
    assert max_stuff_bits(8, extended=True) == 29  # floor((54 + 64 - 1) / 4)


def test_all_zero_frame_by_hand() -> None:
    # id 0, DLC 8, zeros: SOF+id+RTR+IDE+r0 are 15 zeros (3 stuff bits, the last a '1' that
    # starts the DLC's '1'), DLC 1000 then 64 zero data bits: 67 zeros (13 stuff bits).
    frame = Frame(0, bytes(8))
    region = stuffed_region(frame)
    assert region[:19] == "0" * 15 + "1000"
    assert region[19:83] == "0" * 64
    crc = int(region[83:], 2)
    assert crc == _crc15_bits(region[:83])
    crc_stuff = stuff_bit_count("1" + region[83:]) - stuff_bit_count("1")  # run from the '1'
    assert stuff_bit_count(region) == 3 + 13 + crc_stuff
    assert frame_bits(frame) == 111 + 16 + crc_stuff
    assert 111 <= frame_bits(frame) <= 135


def test_worst_case_pattern_reaches_the_bound() -> None:
    bits = "11111" + "00001111" * 5  # each stuff bit starts the next run of four
    assert len(_stuff(bits)) - len(bits) == 11
    assert stuff_bit_count(bits) == (len(bits) - 1) // 4 == 11


@pytest.mark.parametrize("extended", [False, True])
def test_random_frames_match_reference(extended: bool) -> None:
    rng = random.Random(1)
    for _ in range(300):
        dlc = rng.randint(0, 8)
        ident = rng.getrandbits(29 if extended else 11)
        frame = Frame(ident, rng.randbytes(dlc), extended)
        region = stuffed_region(frame)
        assert len(region) == (54 if extended else 34) + 8 * dlc
        assert int(region[-15:], 2) == _crc15_bits(region[:-15])
        assert _crc15_bits(region) == 0  # residue of a codeword
        wire = _stuff(region)
        assert "000000" not in wire and "111111" not in wire
        assert _destuff(wire) == region
        stuff = stuff_bit_count(region)
        assert stuff == len(wire) - len(region)
        assert 0 <= stuff <= max_stuff_bits(dlc, extended)
        assert frame_bits(frame) == unstuffed_bits(dlc, extended) + stuff


def test_eight_byte_frames_within_measured_band() -> None:
    rng = random.Random(2)
    for _ in range(200):
        bits = frame_bits(Frame(rng.getrandbits(11), rng.randbytes(8)))
        assert 111 <= bits <= 135  # docs/BENCHMARKS.md: 222–270 µs at 500 kbit/s


def test_extended_field_layout() -> None:
    region = stuffed_region(Frame(0x1FFFFFFF, b"", True))
    # SOF, 11 ones, SRR=1, IDE=1, 18 ones, RTR=0, r1=0, r0=0, DLC=0000
    assert region[:39] == "0" + "1" * 31 + "000" + "0000"


def test_duration_at_bitrates() -> None:
    frame = Frame(0x123, bytes.fromhex("1122334455667788"))
    bits = frame_bits(frame)
    assert frame_duration_ns(frame) == bits * 2000
    assert frame_duration_ns(frame, 1_000_000) == bits * 1000
    assert frame_duration_ns(frame, 125_000) == bits * 8000


@pytest.mark.parametrize(
    "frame",
    [Frame(0x800, b""), Frame(-1, b""), Frame(1 << 29, b"", True), Frame(1, bytes(9))],
)
def test_impossible_frames_raise(frame: Frame) -> None:
    with pytest.raises(FrameFormatError):
        frame_bits(frame)


def test_bad_bitrate_and_dlc_raise() -> None:
    with pytest.raises(FrameFormatError):
        frame_duration_ns(Frame(1, b""), 0)
    with pytest.raises(FrameFormatError):
        unstuffed_bits(9)


def _payload(rng: random.Random, dlc: int) -> bytes:
    """Random bytes, or bytes rich in long runs (the stuffing edge cases)."""
    kind = rng.random()
    if kind < 0.2:
        return bytes([rng.choice((0x00, 0xFF))] * dlc)
    if kind < 0.5:
        pool = (0x00, 0xFF, 0x0F, 0xF0, 0x01, 0x80, 0x7F, 0xFE, 0x1F, 0xF8, 0x3E, 0xC1)
        return bytes(rng.choice(pool) for _ in range(dlc))
    return rng.randbytes(dlc)


def test_fast_count_equals_bit_string_reference() -> None:
    # frame_bits counts on bytes through tables; the reference counts runs in the bit string.
    rng = random.Random(3)
    for _ in range(5000):
        extended = rng.random() < 0.3
        ident = rng.choice(
            (0, (1 << (29 if extended else 11)) - 1, rng.getrandbits(29 if extended else 11))
        )
        frame = Frame(ident, _payload(rng, rng.randint(0, 8)), extended)
        region = stuffed_region(frame)
        assert frame_bits(frame) == len(region) + stuff_bit_count(region) + 13, frame


def test_uncached_count_equals_bit_string_reference() -> None:
    # count_frame_bits (what vbus.sim calls): CRC by byte position, stuffing with a carried count.
    rng = random.Random(4)
    for _ in range(5000):
        extended = rng.random() < 0.3
        frame = Frame(rng.getrandbits(29 if extended else 11), _payload(rng, rng.randint(0, 8)))
        frame = Frame(frame.arbitration_id, frame.data, extended)
        region = stuffed_region(frame)
        assert count_frame_bits(frame) == len(region) + stuff_bit_count(region) + 13, frame
        assert frame_bits(frame) == count_frame_bits(frame)


def _reference_bits(frame: Frame) -> int:
    region = stuffed_region(frame)
    return len(region) + stuff_bit_count(region) + 13


@pytest.mark.parametrize("extended", [False, True])
def test_count_on_run_rich_frames_of_every_dlc(extended: bool) -> None:
    # The stuffing count carried through the tables up to the most stuff bits a frame has.
    top = (1 << (29 if extended else 11)) - 1
    payloads = (0x00, 0xFF, 0x0F, 0xF0, 0x1E, 0xE1, 0x3C, 0x78, 0x87)
    for dlc in range(9):
        for ident in (0, top, 0x555 if not extended else 0x1555_5555, top >> 1):
            for byte in payloads:
                for shift in range(4):
                    data = bytes(((byte << shift | byte >> (8 - shift)) & 0xFF,) * dlc)
                    frame = Frame(ident, data, extended)
                    assert count_frame_bits(frame) == _reference_bits(frame), frame
    worst = Frame(0, bytes.fromhex("0f0f0f0f0f0f0f0f"), extended)
    assert count_frame_bits(worst) <= unstuffed_bits(8, extended) + max_stuff_bits(8, extended)


def test_header_cache_keeps_formats_and_invalid_ids_apart() -> None:
    # 8-byte headers are kept by id << 1 | format: never the entry of another id or format.
    data = bytes.fromhex("0123456789abcdef")
    for ident in (5, 0x7FF, 0):
        std, ext = Frame(ident, data), Frame(ident, data, True)
        assert count_frame_bits(std) == _reference_bits(std)
        assert count_frame_bits(ext) == _reference_bits(ext)
    for bad in (Frame((1 << 29) | 5, data, True), Frame(0x800 | 5, data), Frame(-1, data)):
        with pytest.raises(FrameFormatError):
            count_frame_bits(bad)
    for dlc in (0, 7, 9):
        with pytest.raises(FrameFormatError):
            count_frame_bits(Frame(-1, bytes(dlc)))
    with pytest.raises(FrameFormatError):
        count_frame_bits(Frame(5, bytes(16)))


def test_header_cache_refills_after_its_bound() -> None:
    # More distinct headers than the cache keeps: it is cleared and refilled, counts unchanged.
    rng = random.Random(6)
    for _ in range(3):
        for ident in rng.sample(range(1 << 29), 5000):
            frame = Frame(ident, rng.randbytes(8), True)
            assert count_frame_bits(frame) == _reference_bits(frame), frame
