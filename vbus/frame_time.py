"""Duration of a classic CAN data frame on the wire, from its real bit count.

A classic data frame (ISO 11898-1) is, in transmission order:

- 11-bit id: SOF, id[10:0], RTR, IDE, r0, DLC[3:0] (19 bits), data (8·n), CRC-15;
- 29-bit id: SOF, id[28:18], SRR, IDE, id[17:0], RTR, r1, r0, DLC[3:0] (39 bits), data, CRC-15;

then CRC delimiter, ACK slot, ACK delimiter and 7 EOF bits (10 bits), then 3 bits of
intermission before the next SOF can start. Bit stuffing (a complementary bit after five equal
bits) applies from SOF to the end of the CRC sequence only; the stuff bits count towards the next
run of equal bits. Unstuffed, a frame with its intermission lasts 47 + 8·n bits (11-bit id) or
67 + 8·n bits (29-bit id); stuffing adds at most floor((34 + 8·n - 1) / 4) bits (11-bit id), i.e.
an 8-byte frame occupies 111 to 135 bits.
"""

import re
from typing import Final

from dbc import Frame

from .errors import FrameFormatError

__all__ = [
    "DEFAULT_BITRATE",
    "count_frame_bits",
    "crc15",
    "frame_bits",
    "frame_duration_ns",
    "max_stuff_bits",
    "stuff_bit_count",
    "stuffed_region",
    "unstuffed_bits",
]

DEFAULT_BITRATE = 500_000
"""Bit rate of the brake bus in bit/s (DESIGN.md: 500 kbit/s classic CAN)."""

_CRC15_POLY = 0x4599
_TAIL_BITS = 10  # CRC delimiter, ACK slot, ACK delimiter, 7 x EOF: never stuffed
_INTERMISSION_BITS = 3
_RUNS = re.compile(r"0+|1+")


def _crc15_table() -> tuple[int, ...]:
    table = []
    for byte in range(256):
        crc = byte << 7
        for _ in range(8):
            crc = ((crc << 1) ^ _CRC15_POLY) if crc & 0x4000 else (crc << 1)
        table.append(crc & 0x7FFF)
    return tuple(table)


_TABLE: Final = _crc15_table()


def crc15(data: bytes) -> int:
    """CRC-15/CAN (poly 0x4599, init 0, no reflection, no final xor) over whole bytes.

    Parameters
    ----------
    data : bytes
        The message, most significant bit first.

    Returns
    -------
    int
        The 15-bit CRC; ``crc15(b"123456789") == 0x059E`` (the catalogue check value).
    """
    crc = 0
    for byte in data:
        crc = ((crc << 8) & 0x7FFF) ^ _TABLE[((crc >> 7) ^ byte) & 0xFF]
    return crc


def _check(frame: Frame) -> None:
    limit = 1 << 29 if frame.is_extended_id else 1 << 11
    if not 0 <= frame.arbitration_id < limit:
        kind = "29" if frame.is_extended_id else "11"
        raise FrameFormatError(f"id 0x{frame.arbitration_id:X} does not fit {kind} bits")
    if len(frame.data) > 8:
        raise FrameFormatError(f"classic CAN carries at most 8 bytes, got {len(frame.data)}")


def _header_bits(frame: Frame, n: int) -> tuple[int, int]:
    """The bits from SOF to the DLC of a data frame of ``n`` bytes, and how many there are."""
    ident = frame.arbitration_id
    if frame.is_extended_id:
        # SOF=0, id A, SRR=1, IDE=1, id B, RTR=0, r1=0, r0=0, DLC
        return (((((ident >> 18) << 2) | 0b11) << 18 | (ident & 0x3FFFF)) << 7) | n, 39
    # SOF=0, id, RTR=0, IDE=0, r0=0, DLC
    return (ident << 7) | n, 19


def stuffed_region(frame: Frame) -> str:
    """The bits from SOF to the last CRC bit, before stuffing, as a string of '0'/'1'.

    Parameters
    ----------
    frame : Frame
        A classic CAN data frame (not remote).

    Returns
    -------
    str
        34 + 8·n characters for an 11-bit id, 54 + 8·n for a 29-bit id.
    """
    _check(frame)
    n = len(frame.data)
    head, head_len = _header_bits(frame, n)
    value = (head << (8 * n)) | int.from_bytes(frame.data, "big")
    length = head_len + 8 * n
    # Init 0 makes the CRC blind to leading zeros, so left-padding to whole bytes is exact.
    crc = crc15(value.to_bytes((length + 7) // 8, "big"))
    return format((value << 15) | crc, f"0{length + 15}b")


def stuff_bit_count(bits: str) -> int:
    """Number of stuff bits a transmitter inserts into a bit string.

    Parameters
    ----------
    bits : str
        The unstuffed bits ('0'/'1'), in transmission order.

    Returns
    -------
    int
        Stuff bits, including one after the last bit when it ends a run of five.
    """
    stuff = 0
    carry = 0  # a stuff bit has the value of the next natural run, so it starts that run
    for run in _RUNS.findall(bits):
        total = carry + len(run)
        stuff += total // 5
        carry = 1 if total >= 5 and total % 5 == 0 else 0
    return stuff


def unstuffed_bits(dlc: int, extended: bool = False) -> int:
    """Bits of a data frame with its 3-bit intermission, without stuff bits.

    Parameters
    ----------
    dlc : int
        Payload length in bytes, 0 to 8.
    extended : bool
        True for a 29-bit id.

    Returns
    -------
    int
        47 + 8·dlc (11-bit id) or 67 + 8·dlc (29-bit id).
    """
    if not 0 <= dlc <= 8:
        raise FrameFormatError(f"classic CAN carries 0 to 8 bytes, got {dlc}")
    return (39 if extended else 19) + 8 * dlc + 15 + _TAIL_BITS + _INTERMISSION_BITS


def max_stuff_bits(dlc: int, extended: bool = False) -> int:
    """Worst-case stuff bits of the data frame of :func:`unstuffed_bits` (same parameters):
    floor((L - 1) / 4) over its L stuffed bits, SOF to the CRC (Davis et al. 2007).

    Returns
    -------
    int
        floor((33 + 8·dlc) / 4) (11-bit id) or floor((53 + 8·dlc) / 4) (29-bit id).
    """
    region = unstuffed_bits(dlc, extended) - _TAIL_BITS - _INTERMISSION_BITS
    return (region - 1) // 4


def _stuff_walk(value: int, width: int, state: int) -> tuple[int, int]:
    """Feed `width` bits of `value` (MSB first) to the stuffing state; the reference step.

    A state is ``4 * bit + run - 1``: the value of the last bit on the wire and the length
    (1 to 4) of the run of equal bits it ends; a run reaching five gets a complementary stuff
    bit, which starts the next run (so a state never holds a run of five).
    Returns the new state and the stuff bits inserted.
    """
    bit, run = state >> 2, (state & 3) + 1
    stuff = 0
    for shift in range(width - 1, -1, -1):
        b = (value >> shift) & 1
        if b == bit:
            run += 1
        else:
            bit, run = b, 1
        if run == 5:
            stuff += 1
            bit, run = bit ^ 1, 1
    return 4 * bit + run - 1, stuff


def _stuff_table(width: int) -> tuple[int, ...]:
    # Entry [state << width | chunk]: (new state << 8) | stuff bits, for one add and one mask.
    table = []
    for state in range(8):
        for chunk in range(1 << width):
            new, stuff = _stuff_walk(chunk, width, state)
            table.append(new << 8 | stuff)
    return tuple(table)


# The most stuff bits any classic frame has, floor((54 + 64 - 1) / 4) (29-bit id, 8 bytes): the
# running count of a frame fits in 5 bits.
_MAX_STUFF = 29


def _carried_stuff_table(width: int) -> tuple[int, ...]:
    """The stuffing step over `width` bits with the running stuff count carried in the entry.

    Entry [count << (width + 3) | state << width | chunk]: (count + stuff) << 11 | new state << 8,
    whatever the width: the entry ORed with the next byte is the next index of the 8-bit table,
    and the entry >> 1 ORed with the next 7 bits that of the 7-bit one. So a frame's bits from
    the header's state on cost one OR and one subscript per byte, and the count is the last
    entry >> 11. Equal entries share one int (the tables hold a few hundred distinct values).
    """
    base = [(entry & 0xFF) << 11 | (entry & 0x700) for entry in _stuff_table(width)]
    table: list[int] = []
    for count in range(_MAX_STUFF + 1):
        shifted = {value: value + (count << 11) for value in set(base)}
        table += map(shifted.__getitem__, base)
    return tuple(table)


# The tables are Final: a compiled module then reads them from C statics, not from its
# namespace dict at every use (what the per-frame count_frame_bits is made of).
_CARRIED8: Final = _carried_stuff_table(8)
_CARRIED7: Final = _carried_stuff_table(7)


def _crc15_position_tables() -> tuple[tuple[int, ...], ...]:
    """[k][byte]: the CRC-15 of `byte` followed by k zero bytes.

    CRC-15/CAN (init 0, no final xor) is linear: the CRC of a message is the xor of what each
    byte contributes where it stands, so a payload's CRC is one lookup and one xor per byte,
    without the shifts of the byte-at-a-time register.
    """
    return tuple(tuple(crc15(bytes((byte,)) + bytes(k)) for byte in range(256)) for k in range(8))


_CRC_AT: Final = _crc15_position_tables()
# Each position's table under its own name, for the 8-byte expression of count_frame_bits.
_CRC_AT0: Final = _CRC_AT[0]
_CRC_AT1: Final = _CRC_AT[1]
_CRC_AT2: Final = _CRC_AT[2]
_CRC_AT3: Final = _CRC_AT[3]
_CRC_AT4: Final = _CRC_AT[4]
_CRC_AT5: Final = _CRC_AT[5]
_CRC_AT6: Final = _CRC_AT[6]
_CRC_AT7: Final = _CRC_AT[7]
# Headers by (id, format, DLC), and those of 8-byte frames by id << 1 | format: an int key
# (injective over all ints, so an invalid id never meets a valid one's entry) costs less than
# building and hashing a tuple, on the path every frame of the brake bus takes.
_HEADS: Final[dict[tuple[int, bool, int], tuple[int, int, int]]] = {}
_HEADS8: Final[dict[int, tuple[int, int, int]]] = {}
_HEADS_MAX: Final = 4096


def _head(frame: Frame, n: int) -> tuple[int, int, int]:
    """What a frame's bits before its data give: (CRC, stuff entry, bits).

    The CRC is the header's followed by `n` zero bytes (the data's part is xored in by
    position); the entry is the stuffing state after the header with its stuff bits as the
    count (see _carried_stuff_table); the bits are the frame's without any stuff bit.
    """
    _check(frame)
    head, head_len = _header_bits(frame, n)
    # Init 0 makes the CRC blind to leading zeros, so left-padding to whole bytes is exact.
    crc = crc15(head.to_bytes((head_len + 7) // 8, "big") + bytes(n))
    # After SOF (always 0) the state is a run of one 0: state 0.
    state, stuff = _stuff_walk(head, head_len - 1, 0)
    bits = head_len + 8 * n + 15 + _TAIL_BITS + _INTERMISSION_BITS
    entry = (crc, stuff << 11 | state << 8, bits)
    if n == 8:
        if len(_HEADS8) >= _HEADS_MAX:
            _HEADS8.clear()
        _HEADS8[frame.arbitration_id << 1 | frame.is_extended_id] = entry
    else:
        if len(_HEADS) >= _HEADS_MAX:
            _HEADS.clear()
        _HEADS[(frame.arbitration_id, frame.is_extended_id, n)] = entry
    return entry


def count_frame_bits(frame: Frame) -> int:
    """Bits a frame occupies on the bus: stuffed SOF..CRC, the 10-bit tail, 3-bit intermission.

    Equal to ``len(r) + stuff_bit_count(r) + 13`` with ``r = stuffed_region(frame)`` (the
    reference, tested on random frames), computed on bytes through tables: the CRC-15 as the
    xor of each data byte's contribution at its position, the stuffing state and count a byte
    at a time, both from the header's, which depends only on the id and the DLC and is kept per
    (id, format, DLC). Not cached: the simulated bus calls it once per transmission, and in a
    run nearly every frame is new (the alive counter and the CRC change its bytes), so a
    cache would cost a hash per frame and save nothing. Also exported as ``frame_bits``.

    Parameters
    ----------
    frame : Frame
        A classic CAN data frame.

    Returns
    -------
    int
        Bit times from SOF until the bus is free for the next SOF.
    """
    data = frame.data
    carried = _CARRIED8
    if len(data) == 8:
        # The classic 8-byte frame of the brake bus, the bus's hot path: two expressions over
        # the eight bytes (no local stored and reloaded per byte); the loop below is the same
        # count for every other length (why both: docs/BENCHMARKS.md, "The simulated bus's own
        # cost").
        try:
            crc, entry, bits = _HEADS8[frame.arbitration_id << 1 | frame.is_extended_id]
        except KeyError:
            crc, entry, bits = _head(frame, 8)
        b0, b1, b2, b3, b4, b5, b6, b7 = data
        crc ^= (
            _CRC_AT7[b0] ^ _CRC_AT6[b1] ^ _CRC_AT5[b2] ^ _CRC_AT4[b3]
            ^ _CRC_AT3[b4] ^ _CRC_AT2[b5] ^ _CRC_AT1[b6] ^ _CRC_AT0[b7]
        )  # fmt: skip
        entry = carried[
            carried[
                carried[carried[carried[carried[carried[carried[entry | b0] | b1] | b2] | b3] | b4]
                | b5]
            | b6]
        | b7]  # fmt: skip
    else:
        n = len(data)
        head = _HEADS.get((frame.arbitration_id, frame.is_extended_id, n))
        crc, entry, bits = _head(frame, n) if head is None else head
        position = n
        for byte in data:
            position -= 1
            crc ^= _CRC_AT[position][byte]
            entry = carried[entry | byte]
    # The 15 CRC bits, the top 7 then the low 8, the count carried through both.
    return bits + (carried[_CARRIED7[entry >> 1 | crc >> 8] | crc & 0xFF] >> 11)


#: :func:`count_frame_bits` under its public name.
frame_bits = count_frame_bits


def frame_duration_ns(frame: Frame, bitrate: int = DEFAULT_BITRATE) -> int:
    """Time a frame holds the bus, rounded to the nearest nanosecond.

    Parameters
    ----------
    frame : Frame
        A classic CAN data frame.
    bitrate : int
        Bit rate in bit/s.

    Returns
    -------
    int
        ``frame_bits(frame)`` bit times in ns (e.g. 111 bits at 500 kbit/s: 222 000 ns).
    """
    if bitrate <= 0:
        raise FrameFormatError(f"bit rate must be positive, got {bitrate}")
    return (frame_bits(frame) * 1_000_000_000 + bitrate // 2) // bitrate
