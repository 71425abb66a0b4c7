"""A message as bit fields of one little-endian integer, and the integer pack/unpack on them.

The fields are read once from a cantools :class:`~cantools.database.can.Message`; packing and
unpacking on them give byte for byte what cantools encodes and decodes, at a fraction of its
cost (the codec's fast path, :mod:`dbc.codec`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from cantools.database.can import Message
from cantools.database.conversion import (
    IdentityConversion,
    LinearConversion,
    LinearIntegerConversion,
    NamedSignalConversion,
)
from cantools.database.namedsignalvalue import NamedSignalValue

__all__ = ["Field", "layout", "pack", "unpack"]


@dataclass(frozen=True, slots=True)
class Field:
    """Where one signal sits in a little-endian (Intel) integer layout, and its scaling.

    ``linear`` (scale, offset) is set when the conversion is cantools' plain linear one, so
    ``raw * scale + offset`` and ``round((value - offset) / scale)`` are exactly its arithmetic;
    otherwise the conversion object itself is called.
    """

    name: str
    start: int
    length: int
    mask: int
    signed: bool
    low: int  # smallest raw value the field holds
    high: int  # largest raw value the field holds
    conversion: object
    linear: tuple[float, float] | None
    choices: Mapping[int, str | NamedSignalValue] | None
    # The conversion maps an int to itself (scale 1, offset 0, integer raw values).
    unit: bool
    # The conversion (or the value table's inner one) is cantools' IdentityConversion.
    identity: bool


def layout(message: Message, skip: frozenset[str] = frozenset()) -> tuple[Field, ...] | None:
    """The message as bit fields of one little-endian integer, None if cantools must do it.

    Signals named in `skip` are left out (their bits pack as 0 and are not unpacked): the
    SecOC freshness value and MAC, which :mod:`dbc.secoc` writes and reads as bytes.

    Covered: plain (not multiplexed, not container) messages of little-endian integer signals
    with cantools' linear, identity or value-table conversions, i.e. every message of
    ``brake.dbc``. The fields then give byte for byte what cantools encodes and decodes
    (tests/dbc checks it against cantools), at a fraction of its cost.
    """
    if message.is_container or message.is_multiplexed():
        return None
    fields = []
    for signal in message.signals:
        if signal.name in skip:
            continue
        conversion = signal.conversion
        inner = conversion._conversion if isinstance(conversion, NamedSignalConversion) else None
        base = conversion if inner is None else inner
        if signal.byte_order != "little_endian" or signal.is_float or base.is_float:
            return None
        if type(base) not in (LinearConversion, LinearIntegerConversion, IdentityConversion):
            return None
        linear = None
        if type(base) is LinearConversion:
            linear = (base.scale, base.offset)
        length = signal.length
        if signal.is_signed:
            low, high = -(1 << (length - 1)), (1 << (length - 1)) - 1
        else:
            low, high = 0, (1 << length) - 1
        choices = conversion.choices if inner is not None else None
        unit = type(base) is IdentityConversion or (
            type(base) is LinearIntegerConversion and base.scale == 1 and base.offset == 0
        )
        fields.append(
            Field(
                signal.name,
                signal.start,
                length,
                (1 << length) - 1,
                bool(signal.is_signed),
                low,
                high,
                conversion,
                linear,
                choices,
                unit,
                type(base) is IdentityConversion,
            )
        )
    return tuple(fields)


def pack(fields: tuple[Field, ...], data: Mapping[str, object], length: int) -> bytes | None:
    """The payload cantools' ``encode(data, strict=False)`` gives; None to let cantools do it.

    Raw values are computed by cantools' own conversions (or their exact arithmetic); a value
    cantools handles otherwise (a ``NamedSignalValue``, a raw value that does not fit its
    field) returns None so that cantools' behaviour, result or error, stays the reference.
    """
    packed = 0
    for f in fields:
        value = data[f.name]
        cls = value.__class__
        if cls is float or cls is int:
            linear = f.linear
            if linear is not None:
                raw = round((value - linear[1]) / linear[0])  # type: ignore[operator]
            else:
                raw = f.conversion.numeric_scaled_to_raw(value)  # type: ignore[attr-defined]
        elif isinstance(value, (int, float)) and not isinstance(value, NamedSignalValue):
            raw = f.conversion.numeric_scaled_to_raw(value)  # type: ignore[attr-defined]
        elif cls is str and f.choices is not None:
            raw = f.conversion.choice_to_number(value)  # type: ignore[attr-defined]
        else:
            return None
        if raw.__class__ is not int or not f.low <= raw <= f.high:
            return None
        packed |= (raw & f.mask) << f.start
    return packed.to_bytes(length, "little")


def unpack(fields: tuple[Field, ...], data: bytes) -> dict[str, object]:
    """What cantools' ``decode(data, decode_choices=True, scaling=True)`` gives."""
    bits = int.from_bytes(data, "little")
    values: dict[str, object] = {}
    for f in fields:
        raw = (bits >> f.start) & f.mask
        if f.signed and raw > f.high:
            raw -= f.mask + 1
        choices = f.choices
        if choices is not None and (choice := choices.get(raw)) is not None:
            values[f.name] = choice
            continue
        linear = f.linear
        if linear is not None:
            values[f.name] = raw * linear[0] + linear[1]
        else:
            values[f.name] = f.conversion.raw_to_scaled(raw, False)  # type: ignore[attr-defined]
    return values
