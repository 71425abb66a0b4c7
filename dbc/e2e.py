"""AUTOSAR E2E Profile 1 protection, configured by the DBC alone.

A message is protected when its ``E2E_Profile`` attribute is ``P01``. Its data id is the
``E2E_DataID`` attribute, the data-id inclusion mode ``E2E_DataIDMode`` (``BOTH``, ``ALT``,
``LOW``, ``NIBBLE``), the bytes the CRC covers ``E2E_DataLength`` (the CRC byte and the data
after it up to that length; 0, the default, for the whole message: a SecOC-secured message's
CRC covers its authentic part only, :mod:`dbc.secoc`). The CRC and counter are the signals
``<MESSAGE>_CRC`` and ``<MESSAGE>_Counter``. Profile 1 fixes their placement relative to each
other (CRC byte at the header offset, counter in the low nibble of the next byte);
:func:`spec_for` derives the header offset from the CRC signal and rejects a DBC whose counter
is not where Profile 1 puts it.

The CRC itself (CRC-8 SAE J1850, chained as Profile 1 specifies) is computed by the
``autosar-e2e`` package, not here. The alive counter's continuity, which needs the previous
frame, is judged by :func:`counter_status` for the receivers that keep that state.
"""

from __future__ import annotations

import enum
import functools
from dataclasses import dataclass

import e2e.p01
from cantools.database.can import Database, Message, Signal

from dbc.errors import DatabaseError, NotProtectedError, UnknownIdError

__all__ = ["CounterStatus", "E2ESpec", "check", "counter_status", "protect", "spec_for", "verify"]

PROFILE_ATTRIBUTE = "E2E_Profile"
DATA_ID_ATTRIBUTE = "E2E_DataID"
DATA_ID_MODE_ATTRIBUTE = "E2E_DataIDMode"
DATA_LENGTH_ATTRIBUTE = "E2E_DataLength"
PROFILE_1 = "P01"

_DATA_ID_MODES = {
    "BOTH": e2e.p01.E2E_P01_DATAID_BOTH,
    "ALT": e2e.p01.E2E_P01_DATAID_ALT,
    "LOW": e2e.p01.E2E_P01_DATAID_LOW,
    "NIBBLE": e2e.p01.E2E_P01_DATAID_NIBBLE,
}


@dataclass(frozen=True, slots=True)
class E2ESpec:
    """E2E Profile 1 configuration of one message, as read from the DBC.

    Attributes
    ----------
    message_name : str
        Name of the protected message.
    data_id : int
        16-bit E2E data id (``E2E_DataID``).
    data_id_mode : int
        ``e2e.p01.E2E_P01_DATAID_*`` constant (``E2E_DataIDMode``).
    offset : int
        Byte offset of the E2E header (the CRC byte), from the CRC signal's start bit.
    length : int
        Number of payload bytes the frame must have (the DBC message length).
    data_length : int
        Bytes the CRC covers, counted from byte 0 (``E2E_DataLength``, the message length when
        the attribute is 0 or unset): the CRC is over the data id and the bytes after the CRC
        byte up to this length, as ``autosar-e2e``'s ``length`` argument.
    crc_signal : str
        Name of the CRC signal.
    counter_signal : str
        Name of the alive-counter signal.
    counter_modulus : int
        Counter wrap: the counter signal's DBC maximum + 1.
    """

    message_name: str
    data_id: int
    data_id_mode: int
    offset: int
    length: int
    data_length: int
    crc_signal: str
    counter_signal: str
    counter_modulus: int


def message_attribute(database: Database, message: Message, name: str) -> object:
    """Return a message attribute's value, its definition's default if unset, enums by name."""
    definitions = database.dbc.attribute_definitions if database.dbc else {}
    definition = definitions.get(name)
    attributes = message.dbc.attributes if message.dbc else {}
    attribute = attributes.get(name)
    if attribute is not None:
        value: object = attribute.value
    elif definition is not None:
        value = definition.default_value
    else:
        return None
    # cantools gives an explicitly set ENUM as its index, a default as its name.
    if definition is not None and definition.type_name == "ENUM" and isinstance(value, int):
        value = definition.choices[value]
    return value


def _signal(message: Message, name: str) -> Signal:
    try:
        return message.get_signal_by_name(name)
    except KeyError:
        raise DatabaseError(f"{message.name}: E2E protected but has no signal {name}") from None


def _bits(signal: Signal) -> set[int]:
    """The bits ``signal`` occupies, numbered as a little-endian start bit is (byte * 8 + bit,
    bit 0 the least significant)."""
    if signal.byte_order == "little_endian":
        return set(range(signal.start, signal.start + signal.length))
    bits: set[int] = set()
    bit = signal.start  # big-endian: from its most significant bit down
    for _ in range(signal.length):
        bits.add(bit)
        bit = bit - 1 if bit % 8 else bit + 15  # bit 0 of a byte: bit 7 of the next one
    return bits


def _check_nibble_free(message: Message, first: int) -> None:
    """Profile 1's NIBBLE mode writes the data id's bits 8-11 into bits ``first`` ..
    ``first + 3`` (the high nibble of the counter's byte): a signal there would be sent with
    the data id's bits in it, and every frame whose signal differs from them fail the check."""
    nibble = set(range(first, first + 4))
    over = [signal.name for signal in message.signals if _bits(signal) & nibble]
    if over:
        raise DatabaseError(
            f"{message.name}: {DATA_ID_MODE_ATTRIBUTE} NIBBLE writes the data id's bits 8-11 "
            f"into bits {first}-{first + 3}, where its signals {', '.join(over)} are"
        )


def spec_for(database: Database, message: Message) -> E2ESpec | None:
    """Read the E2E Profile 1 configuration of `message` from `database`.

    Parameters
    ----------
    database : cantools.database.can.Database
        The database holding `message` (it holds the attribute definitions and defaults).
    message : cantools.database.can.Message

    Returns
    -------
    E2ESpec or None
        None if the message is not protected.

    Raises
    ------
    DatabaseError
        If the message is protected but its data id, CRC or counter is missing or misplaced,
        or in the ``NIBBLE`` data-id mode with a signal where that mode writes the data id.
    """
    profile = message_attribute(database, message, PROFILE_ATTRIBUTE)
    if profile != PROFILE_1:
        if profile not in (None, "NONE"):
            raise DatabaseError(f"{message.name}: unsupported {PROFILE_ATTRIBUTE} {profile!r}")
        return None
    data_id = message_attribute(database, message, DATA_ID_ATTRIBUTE)
    if not isinstance(data_id, int) or not 0 <= data_id <= 0xFFFF:
        raise DatabaseError(f"{message.name}: {DATA_ID_ATTRIBUTE} must be a 16-bit integer")
    mode_name = message_attribute(database, message, DATA_ID_MODE_ATTRIBUTE)
    if mode_name not in _DATA_ID_MODES:
        raise DatabaseError(f"{message.name}: bad {DATA_ID_MODE_ATTRIBUTE} {mode_name!r}")
    crc = _signal(message, f"{message.name}_CRC")
    counter = _signal(message, f"{message.name}_Counter")
    # Profile 1 layout: CRC = the whole header byte, counter = low nibble of the next byte.
    crc_ok = crc.length == 8 and crc.start % 8 == 0 and not crc.is_signed
    offset = crc.start // 8
    counter_ok = (
        counter.byte_order == "little_endian"
        and counter.start == 8 * (offset + 1)
        and counter.length == 4
        and not counter.is_signed
        and counter.minimum in (None, 0)
    )
    if not (crc_ok and counter_ok and offset + 2 <= message.length):
        raise DatabaseError(f"{message.name}: CRC/counter placement violates E2E Profile 1")
    if mode_name == "NIBBLE":
        _check_nibble_free(message, 8 * (offset + 1) + 4)
    data_length = message_attribute(database, message, DATA_LENGTH_ATTRIBUTE)
    if data_length in (None, 0):
        data_length = message.length
    if not isinstance(data_length, int) or not offset + 2 <= data_length <= message.length:
        raise DatabaseError(
            f"{message.name}: {DATA_LENGTH_ATTRIBUTE} {data_length!r} must cover the CRC and "
            f"counter bytes and lie within the message ({offset + 2}..{message.length})"
        )
    # Profile 1 counters run 0..14 when the DBC does not say otherwise.
    maximum = counter.maximum if counter.maximum is not None else 14
    return E2ESpec(
        message_name=message.name,
        data_id=data_id,
        data_id_mode=_DATA_ID_MODES[str(mode_name)],
        offset=offset,
        length=message.length,
        data_length=data_length,
        crc_signal=crc.name,
        counter_signal=counter.name,
        counter_modulus=int(maximum) + 1,
    )


def protect(spec: E2ESpec, data: bytearray) -> None:
    """Write the Profile 1 CRC into `data` in place; the counter must already be set.

    Parameters
    ----------
    spec : E2ESpec
    data : bytearray
        Complete payload of ``spec.length`` bytes; the CRC covers its first
        ``spec.data_length``.
    """
    # increment_counter=False: the codec writes the caller's counter through the DBC signal.
    e2e.p01.e2e_p01_protect(
        data,
        spec.data_id,
        data_id_mode=spec.data_id_mode,
        length=spec.data_length,
        offset=spec.offset,
        increment_counter=False,
    )


def check(spec: E2ESpec, data: bytes) -> bool:
    """Return True if `data` has the message's length and a correct Profile 1 CRC.

    The CRC is checked over ``spec.data_length`` bytes; the bytes after them (a secured
    message's freshness value and MAC) are not the E2E layer's.

    The library's check also refuses an alive counter of 15 (Profile 1 counts 0..14), correct
    CRC or not: the codec reports such a frame as a :class:`~dbc.errors.CrcError`.
    """
    if len(data) != spec.length:
        return False
    # The library insists on a mutable buffer even for checking.
    return bool(
        e2e.p01.e2e_p01_check(
            bytearray(data),
            spec.data_id,
            data_id_mode=spec.data_id_mode,
            length=spec.data_length,
            offset=spec.offset,
        )
    )


@functools.cache
def _specs(database: Database) -> dict[tuple[int, bool], E2ESpec | None]:
    return {
        (message.frame_id, message.is_extended_frame): spec_for(database, message)
        for message in database.messages
    }


def verify(
    database: Database, arbitration_id: int, data: bytes, is_extended_id: bool = False
) -> bool:
    """Check a logged frame's E2E Profile 1 CRC using nothing but the DBC.

    Parameters
    ----------
    database : cantools.database.can.Database
        E.g. ``cantools.database.load_file("brake.dbc")`` or :func:`dbc.load_database`.
    arbitration_id : int
    data : bytes
    is_extended_id : bool

    Returns
    -------
    bool
        True if the length and the CRC are right. The alive counter is not judged (continuity
        needs the previous frame).

    Raises
    ------
    UnknownIdError
        If the id is not in the database.
    NotProtectedError
        If the message is not E2E protected.
    """
    specs = _specs(database)
    key = (arbitration_id, is_extended_id)
    if key not in specs:
        raise UnknownIdError(f"unknown arbitration id 0x{arbitration_id:x}")
    spec = specs[key]
    if spec is None:
        raise NotProtectedError(f"id 0x{arbitration_id:x} is not E2E protected")
    return check(spec, data)


class CounterStatus(enum.Enum):
    """The alive-counter part of a Profile 1 check (``E2E_P01CheckStatusType``).

    ``INITIAL``, ``OK`` and ``OK_SOME_LOST`` accept the frame; ``REPEATED`` (a stale or
    duplicated frame) and ``WRONG_SEQUENCE`` (a jump above the largest accepted step, or a
    replayed old frame) reject it.
    """

    INITIAL = "initial"  # no reference counter yet (the first frame)
    OK = "ok"  # delta 1
    OK_SOME_LOST = "ok_some_lost"  # 2 <= delta <= max_delta
    REPEATED = "repeated"  # delta 0
    WRONG_SEQUENCE = "wrong_sequence"  # delta > max_delta


def counter_status(last: int | None, counter: int, modulus: int, max_delta: int) -> CounterStatus:
    """Judge a received alive counter against the previous one (Profile 1 semantics).

    ``delta = (counter - last) mod modulus``: 0 is a repeated frame, 1 the next one,
    ``2..max_delta`` the next after ``delta - 1`` lost frames, more a wrong sequence. As in
    Profile 1 the receiver then takes `counter` as its new reference whatever the result
    (after a wrong sequence it resynchronises, or one lost burst would fail every later
    frame); that state is the caller's.

    Parameters
    ----------
    last : int or None
        The previous received counter, None before the first frame (any counter is accepted).
    counter : int
        The received counter.
    modulus : int
        Counter wrap (:attr:`E2ESpec.counter_modulus`: 15 for Profile 1's 0..14).
    max_delta : int
        Largest accepted step (Profile 1's ``MaxDeltaCounter``), in ``[1, modulus - 1]``.

    Returns
    -------
    CounterStatus
    """
    if last is None:
        return CounterStatus.INITIAL
    delta = (counter - last) % modulus
    if delta == 1:
        return CounterStatus.OK
    if delta == 0:
        return CounterStatus.REPEATED
    if delta > max_delta:
        return CounterStatus.WRONG_SEQUENCE
    return CounterStatus.OK_SOME_LOST
