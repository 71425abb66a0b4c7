"""Strict codec: physical values <-> :class:`~dbc.frame.Frame`, with E2E Profile 1.

Everything about a message that decode needs is resolved once, at construction, into a
per-id table (:mod:`dbc.table`), because decode is on the simulation's hot path (one call per
frame per node). Here: the public codec, which finds a message's encoder or decoder
(:mod:`dbc.message_codec`: its generated function, :mod:`dbc.specialise`, and behind it the
general path), and that general path.
"""

from __future__ import annotations

import weakref
from collections.abc import Mapping
from functools import partial
from typing import cast

from cantools.database.can import Database
from cantools.database.errors import DecodeError
from cantools.database.errors import EncodeError as CantoolsEncodeError
from cantools.database.namedsignalvalue import NamedSignalValue

from dbc import e2e, secoc
from dbc.database import load_database
from dbc.errors import (
    CrcError,
    EncodeError,
    FrameError,
    LengthError,
    RangeError,
    UnknownIdError,
    UnknownMessageError,
)
from dbc.frame import Decoded, Frame, SignalValue
from dbc.layout import pack, unpack
from dbc.message_codec import MessageDecoder, MessageEncoder
from dbc.specialise import built_factories, decoder_for, encoder_for
from dbc.table import Entry, entry_for

__all__ = ["Codec", "Decoded", "MessageDecoder", "MessageEncoder", "SignalValue"]


def _encode_general(
    entry: Entry,
    name: str,
    signals: Mapping[str, SignalValue],
    counter: object,
) -> Frame:
    """:meth:`Codec.encode` the general way: every check in order, cantools' layout or
    :func:`dbc.layout.pack`, then the E2E protection."""
    spec = entry.e2e
    data = dict(signals)
    if data.keys() != entry.inputs:
        raise EncodeError(
            f"{name}: unknown signals {sorted(data.keys() - entry.inputs)}, "
            f"missing signals {sorted(entry.inputs - data.keys())}"
        )
    if spec is not None:
        if not isinstance(counter, int) or isinstance(counter, bool):
            raise EncodeError(f"{name}: E2E protected, needs an integer counter")
        data[spec.counter_signal] = counter % spec.counter_modulus
        data[spec.crc_signal] = 0
    elif counter is not None:
        raise EncodeError(f"{name}: not E2E protected, takes no counter")
    secured = entry.secoc
    if secured is not None:
        # Unauthenticated: 0 (pack() leaves these bits 0; cantools' encode needs them).
        data[secured.freshness_signal] = 0
        data[secured.mac_signal] = 0
    for signal_name, low, high, check in entry.encode_checks:
        value = data[signal_name]
        if (value.__class__ is float or value.__class__ is int) and low <= value <= high:
            continue  # the common case, without a call
        check.check(name, value)
    try:
        fields = entry.fields
        packed = None if fields is None else pack(fields, data, entry.message.length)
        # Checked above, as cantools' strict mode would (it costs twice the encode itself).
        payload = entry.message.encode(data, strict=False) if packed is None else packed
    except (CantoolsEncodeError, KeyError, ValueError, TypeError, OverflowError) as exc:
        # ValueError/OverflowError: round() of NaN/inf; TypeError: a non-number.
        raise EncodeError(f"{name}: {exc}") from exc
    if spec is not None:
        buffer = bytearray(payload)
        e2e.protect(spec, buffer)
        payload = bytes(buffer)
    return Frame(entry.message.frame_id, payload, bool(entry.message.is_extended_frame))


def _decode_checked(entry: Entry, data: bytes) -> Decoded:
    """:meth:`Codec.decode` of a payload of `entry` the general way: its checks in order
    (DBC length, E2E CRC), then :func:`_decode_general`."""
    if len(data) != entry.length:
        raise LengthError(f"{entry.name}: {len(data)} bytes, expected {entry.length}")
    spec = entry.e2e
    if spec is not None and not e2e.check(spec, data):
        raise CrcError(f"{entry.name}: E2E CRC mismatch")
    return _decode_general(entry, data)


def _decode_general(entry: Entry, data: bytes) -> Decoded:
    # decode() after its frame checks, for any message; raises what the fast path skips.
    message = entry.message
    try:
        values = (
            message.decode(data, decode_choices=True, scaling=True)
            if entry.fields is None
            else unpack(entry.fields, data)
        )
    except DecodeError as exc:
        raise FrameError(f"{message.name}: {exc}") from exc
    if not isinstance(values, dict):  # only container messages decode to a list
        raise FrameError(f"{message.name}: container messages are not supported")
    # Signals without a value table decode to numbers.
    numbers = cast("dict[str, float]", values)
    for name, low, high in entry.range_checks:
        if not low <= numbers[name] <= high:
            raise RangeError(f"{message.name}.{name}: {numbers[name]} outside DBC range")
    for name in entry.choice_signals:
        value = values[name]
        # A raw value outside the value table stays a number in cantools.
        if not isinstance(value, NamedSignalValue):
            raise RangeError(f"{message.name}.{name}: {value} not in its value table")
        values[name] = value.name
    if entry.secoc is not None:  # only cantools' decode gives them
        values.pop(entry.secoc.freshness_signal, None)
        values.pop(entry.secoc.mac_signal, None)
    counter: int | None = None
    if entry.e2e is not None:
        del values[entry.e2e.crc_signal]
        counter = int(numbers.pop(entry.e2e.counter_signal))
    # cantools builds a fresh dict per decode: handing it over is safe.
    return Decoded(message.name, cast("dict[str, SignalValue]", values), counter)


class _Tables:
    """A database's per-message tables and generated fast paths, shared by all its codecs.

    Built on a database's first codec (:func:`_tables_of`), not per codec: a run builds a codec
    per node, and none of them generates the fast paths again. Everything here is a pure
    function of the database, which is read-only once loaded (:func:`dbc.load_database`).
    """

    def __init__(self, database: Database) -> None:
        self.by_name: dict[str, Entry] = {}
        # Standard and extended ids are different frames: one table each.
        self.by_id: tuple[dict[int, Entry], dict[int, Entry]] = ({}, {})
        # Each message's encoder and decoder (dbc.message_codec), made on the message's first
        # use, not here: generating its functions (dbc.specialise) costs as much as the rest of
        # the construction, and many codecs (e.g. one to validate a timing profile's message
        # names) never encode a frame.
        self.encoders: dict[str, MessageEncoder] = {}
        self.decoders: tuple[dict[int, MessageDecoder], dict[int, MessageDecoder]] = ({}, {})
        # The build's compiled factories of these functions, if this is the database it
        # generated them from (dbc.specialise.built_factories); None: exec'd.
        self.compiled = built_factories(database)
        for message in database.messages:
            entry = entry_for(database, message)
            self.by_name[message.name] = entry
            self.by_id[bool(message.is_extended_frame)][message.frame_id] = entry

    def encoder(self, entry: Entry) -> MessageEncoder:
        """`entry`'s encoder, made on its first use."""
        encoder = self.encoders.get(entry.name)
        if encoder is None:
            general = partial(_encode_general, entry, entry.name)
            encoder = MessageEncoder(entry.name, encoder_for(entry, self.compiled), general)
            self.encoders[entry.name] = encoder
        return encoder

    def decoder(self, entry: Entry) -> MessageDecoder:
        """`entry`'s decoder, made on its first use."""
        by_id = self.decoders[entry.extended]
        decoder = by_id.get(entry.frame_id)
        if decoder is None:
            generated = decoder_for(entry, Decoded, self.compiled)
            general = partial(_decode_checked, entry)
            decoder = MessageDecoder(entry.name, entry.frame_id, entry.extended, generated, general)
            by_id[entry.frame_id] = decoder
        return decoder


# Keyed by the database object (identity): a modified copy of a database gets its own tables.
_TABLES: weakref.WeakKeyDictionary[Database, _Tables] = weakref.WeakKeyDictionary()


def _tables_of(database: Database) -> _Tables:
    """The shared tables of ``database``, built on its first codec."""
    tables = _TABLES.get(database)
    if tables is None:
        tables = _TABLES[database] = _Tables(database)
    return tables


class Codec:
    """Strict encode/decode of the messages of a DBC, with E2E Profile 1.

    Parameters
    ----------
    database : cantools.database.can.Database, optional
        Defaults to :func:`dbc.load_database` (``brake.dbc``).
    """

    def __init__(self, database: Database | None = None) -> None:
        self.database = load_database() if database is None else database
        tables = _tables_of(self.database)
        self._tables = tables
        self._by_name = tables.by_name
        self._by_id = tables.by_id
        self._encoders = tables.encoders
        self._decoders = tables.decoders

    def _lookup(self, name: str) -> Entry:
        try:
            return self._by_name[name]
        except KeyError:
            raise UnknownMessageError(f"unknown message {name!r}") from None

    def encode(
        self, name: str, signals: Mapping[str, SignalValue], counter: int | None = None
    ) -> Frame:
        """Encode physical values into a frame, adding the E2E counter and CRC.

        Parameters
        ----------
        name : str
            Message name.
        signals : Mapping[str, float | int | str]
            Every signal of the message except its E2E CRC and counter and its SecOC fields,
            in physical units; value-table signals may be given by name. A secured message's
            freshness value and MAC are encoded 0 (unauthenticated):
            :meth:`dbc.secoc.FreshnessTransmitter.secure` fills them in.
        counter : int, optional
            Alive counter of a protected message, written as ``counter % 15``: the modulus is
            the counter signal's DBC maximum + 1, and Profile 1 counters run 0..14 (15 is
            invalid). Required for protected messages, forbidden for the others.

        Returns
        -------
        Frame

        Raises
        ------
        EncodeError
            Unknown message (:class:`UnknownMessageError`), unknown or missing signal, value
            out of range or not a number, missing or unexpected counter.
        """
        encoder = self._encoders.get(name)
        if encoder is None:  # its first use, or an unknown name (raises)
            encoder = self._tables.encoder(self._lookup(name))
        return encoder.encode(signals, counter)

    def encoder(self, name: str) -> MessageEncoder:
        """The encoder of message `name`: ``encoder(name).encode(signals, counter)`` is
        ``encode(name, signals, counter)``, the message looked up once (a node's per-frame
        calls). :class:`UnknownMessageError` if there is no such message."""
        encoder = self._encoders.get(name)
        return self._tables.encoder(self._lookup(name)) if encoder is None else encoder

    def decoder(self, name: str) -> MessageDecoder:
        """The decoder of message `name`: ``decoder(name).decode(frame)`` is ``decode(frame)``
        for a frame of that message. :class:`UnknownMessageError` if there is no such
        message."""
        return self._tables.decoder(self._lookup(name))

    # The general path, for the tests that compare the generated functions with it.
    _encode_general = staticmethod(_encode_general)

    def decode(self, frame: Frame) -> Decoded:
        """Decode and validate a frame.

        Checks, in order: known id, DBC length, E2E CRC, every value within its DBC range
        (value-table signals: a defined entry). Counter continuity is the receiver's job.

        Parameters
        ----------
        frame : Frame

        Returns
        -------
        Decoded

        Raises
        ------
        UnknownIdError, LengthError, CrcError, RangeError
            All subclasses of :class:`FrameError`.
        """
        decoder = self._decoders[frame.is_extended_id].get(frame.arbitration_id)
        if decoder is None:  # its first use, or an unknown id (raises)
            entry = self._by_id[frame.is_extended_id].get(frame.arbitration_id)
            if entry is None:
                raise UnknownIdError(f"unknown arbitration id 0x{frame.arbitration_id:x}")
            decoder = self._tables.decoder(entry)
        return decoder.decode(frame)

    _decode_general = staticmethod(_decode_general)

    def frame_id(self, name: str) -> int:
        """Return the arbitration id of message `name` (:class:`UnknownMessageError` if none)."""
        return int(self._lookup(name).message.frame_id)

    def message_name(self, arbitration_id: int) -> str | None:
        """Return the name of the standard-id message `arbitration_id`, None if undefined."""
        entry = self._by_id[False].get(arbitration_id)
        return None if entry is None else str(entry.message.name)

    def period_ns(self, name: str) -> int | None:
        """Return the DBC ``GenMsgCycleTime`` of `name` in ns, None if it has none.

        For the event-sent ``BRAKE_PRESSURE_CMD`` this is its nominal period, meant for the
        receiver's timeout supervision.
        """
        cycle_time_ms = self._lookup(name).message.cycle_time
        # cantools gives ms; convert once, here.
        return int(cycle_time_ms) * 1_000_000 if cycle_time_ms else None

    def is_protected(self, name: str) -> bool:
        """Return True if `name` is AUTOSAR E2E Profile 1 protected in the DBC."""
        return self._lookup(name).e2e is not None

    def e2e_spec(self, name: str) -> e2e.E2ESpec | None:
        """Return the E2E configuration of `name` read from the DBC, None if unprotected."""
        return self._lookup(name).e2e

    def secoc_spec(self, name: str) -> secoc.SecOcSpec | None:
        """Return the SecOC configuration of `name` read from the DBC, None if not secured."""
        return self._lookup(name).secoc
