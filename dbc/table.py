"""The codec's table: everything it needs about one message, resolved once from the DBC.

Per message: the strict encode and decode checks, the bit layout (:mod:`dbc.layout`) and the
plans of encode and decode that :mod:`dbc.specialise` turns into the generated fast paths, so
the hot path reads tables (or generated code) instead of asking cantools.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Mapping
from dataclasses import dataclass
from typing import cast

from cantools.database.can import Database, Message, Signal
from cantools.database.conversion import (
    IdentityConversion,
    LinearConversion,
    LinearIntegerConversion,
    NamedSignalConversion,
)
from cantools.database.namedsignalvalue import NamedSignalValue

from dbc import e2e, secoc
from dbc.errors import EncodeError
from dbc.layout import Field, layout

__all__ = ["DecodeStep", "EncodeCheck", "EncodeStep", "Entry", "entry_for"]

# Same slack as cantools' own encode range check, for floating-point scaling of the limits.
_RANGE_SLACK = 1e-6


# One input of the generated encode: (name, low, high, check, scale, offset, unit, identity,
# conversion, names, start, mask, raw low, raw high). low/high: the strict range with slack;
# scale/offset: the plain linear conversion, None otherwise; names: value-table name -> raw.
EncodeStep = tuple[
    str, float, float, "EncodeCheck", float | None, float, bool, bool, object,
    dict[str, int] | None, int, int, int, int,
]  # fmt: skip
# One signal of the generated decode: (name, start, mask, wrap, scale, offset, names, low, high).
# A raw value above wrap is negative (two's complement); scale None: the raw value itself;
# names: raw -> value-table name; low/high: the DBC range check (infinite if none applies).
DecodeStep = tuple[
    str, int, int, int, float | None, float, dict[int, str] | None, float, float
]  # fmt: skip


@dataclass(frozen=True, slots=True)
class Entry:
    """Everything the codec needs about one message, resolved once."""

    message: Message
    e2e: e2e.E2ESpec | None
    # SecOC (dbc.secoc): its freshness and MAC signals are neither inputs nor decoded values.
    secoc: secoc.SecOcSpec | None
    # Signals whose raw range exceeds their DBC [minimum, maximum]: (name, low, high).
    range_checks: tuple[tuple[str, float, float], ...]
    # Value-table signals, decoded to their entry's name.
    choice_signals: tuple[str, ...]
    # Signals the caller gives to encode (all but the E2E CRC and counter, SecOC fields).
    inputs: frozenset[str]
    # The strict checks of every input, done here once so cantools can encode unchecked:
    # (name, low, high, check); low/high include the slack, a plain number within them passes.
    encode_checks: tuple[tuple[str, float, float, EncodeCheck], ...]
    # The bit layout for encoding and decoding without cantools; None: cantools does it.
    fields: tuple[Field, ...] | None
    # The generated encode's plan: per input in signal order (:data:`EncodeStep`), and the E2E
    # counter's field; None where it does not apply (then the general path).
    plan: tuple[EncodeStep, ...] | None
    counter_field: Field | None
    # The generated decode's plan: per returned signal in signal order (:data:`DecodeStep`),
    # and the E2E counter's (start, mask, low, high); None: the general path.
    decode_plan: tuple[DecodeStep, ...] | None
    decode_counter: tuple[int, int, float, float] | None
    # The message's name, id, length and id format (cantools properties, read once).
    name: str
    frame_id: int
    length: int
    extended: bool


@dataclass(frozen=True, slots=True)
class EncodeCheck:
    """What encode checks about one input signal: range (with slack) and value-table names."""

    signal: Signal
    low: float
    high: float
    choices: frozenset[str]

    def check(self, message: str, value: object) -> None:
        """Raise :class:`EncodeError` unless cantools' strict encode would accept `value`."""
        if isinstance(value, (str, NamedSignalValue)):
            if str(value) not in self.choices:
                raise EncodeError(f"{message}.{self.signal.name}: no value-table entry {value!r}")
            return
        if not isinstance(value, (int, float)):  # bool is an int, as in cantools
            raise EncodeError(f"{message}.{self.signal.name}: not a number: {value!r}")
        if self.low <= value <= self.high:  # False for NaN
            return
        # As in cantools: a raw value in the value table needs no range check.
        if self.choices and math.isfinite(value):
            conversion = self.signal.conversion
            if conversion.numeric_scaled_to_raw(value) in (conversion.choices or {}):
                return
        raise EncodeError(
            f"{message}.{self.signal.name}: {value!r} outside "
            f"[{self.signal.minimum}, {self.signal.maximum}]"
        )


def _encode_check(signal: Signal) -> EncodeCheck:
    slack = abs(signal.conversion.scale) * _RANGE_SLACK
    low = -math.inf if signal.minimum is None else signal.minimum - slack
    high = math.inf if signal.maximum is None else signal.maximum + slack
    choices = frozenset(str(v) for v in (signal.choices or {}).values())
    return EncodeCheck(signal, low, high, choices)


def _range_check(signal: Signal) -> tuple[str, float, float] | None:
    """Return the decode range check of `signal`, None if no raw value can violate it.

    No value that is not finite is a measurement, so the range is finite even where the DBC
    gives none: a float signal decodes every bit pattern, ±inf and NaN among them, and a
    scaling as large as 1e305 takes a 16-bit raw value to inf (NaN fails every comparison).
    """
    slack = abs(signal.conversion.scale) * _RANGE_SLACK
    low = -math.inf if signal.minimum is None else signal.minimum - slack
    high = math.inf if signal.maximum is None else signal.maximum + slack
    low, high = max(low, -sys.float_info.max), min(high, sys.float_info.max)
    if not signal.is_float:
        raw_low, raw_high = (
            (-(1 << (signal.length - 1)), (1 << (signal.length - 1)) - 1)
            if signal.is_signed
            else (0, (1 << signal.length) - 1)
        )
        ends = [raw * signal.scale + signal.offset for raw in (raw_low, raw_high)]
        if low <= min(ends) and max(ends) <= high:
            return None
    return (signal.name, low, high)


def entry_for(database: Database, message: Message) -> Entry:
    spec = e2e.spec_for(database, message)
    secoc_spec = secoc.spec_for(database, message)
    e2e_signals = set() if spec is None else {spec.counter_signal, spec.crc_signal}
    secoc_signals = (
        frozenset()
        if secoc_spec is None
        else frozenset((secoc_spec.freshness_signal, secoc_spec.mac_signal))
    )
    checks = []
    choices = []
    for signal in message.signals:
        if signal.choices:
            choices.append(signal.name)
        else:
            check = _range_check(signal)
            if check is not None:
                checks.append(check)
    inputs = frozenset(s.name for s in message.signals if s.name not in e2e_signals | secoc_signals)
    encode_checks = tuple(
        (c.signal.name, c.low, c.high, c)
        for c in (_encode_check(s) for s in message.signals if s.name in inputs)
    )
    fields = layout(message, secoc_signals)
    plan = None
    counter_field = None
    decode_plan = None
    decode_counter = None
    if fields is not None:
        by_name = {f.name: f for f in fields}
        plan = tuple(_encode_step(c, by_name[n]) for n, _, _, c in encode_checks)
        decode_plan, decode_counter = _decode_plan(fields, spec, dict.fromkeys(choices), checks)
        if spec is not None:
            counter_field = by_name[spec.counter_signal]
            # The fast path writes the counter raw and leaves the CRC byte 0 for protect().
            crc_field = by_name[spec.crc_signal]
            if not (
                counter_field.unit
                and counter_field.low == 0
                and spec.counter_modulus - 1 <= counter_field.high
                and crc_field.unit
                and crc_field.low == 0
            ):
                plan = None
    return Entry(
        message,
        spec,
        secoc_spec,
        tuple(checks),
        tuple(choices),
        inputs,
        encode_checks,
        fields,
        plan,
        counter_field,
        decode_plan,
        decode_counter,
        str(message.name),
        int(message.frame_id),
        int(message.length),
        bool(message.is_extended_frame),
    )


def _encode_step(check: EncodeCheck, f: Field) -> EncodeStep:
    low, high = check.low, check.high
    scale, offset = (None, 0.0) if f.linear is None else f.linear
    # cantools' NamedSignalConversion._update_choices(): the inverse value table.
    names = None if f.choices is None else {str(v): k for k, v in f.choices.items()}
    return (
        f.name, low, high, check, scale, offset, f.unit, f.identity, f.conversion, names,
        f.start, f.mask, f.low, f.high,
    )  # fmt: skip


def _decode_plan(
    fields: tuple[Field, ...],
    spec: e2e.E2ESpec | None,
    choice_signals: Mapping[str, None],
    range_checks: list[tuple[str, float, float]],
) -> tuple[tuple[DecodeStep, ...] | None, tuple[int, int, float, float] | None]:
    """The generated decode's plan: what :func:`.unpack` and :meth:`.Codec.decode` do.

    None where the plain steps would not give exactly their result (an E2E CRC or counter
    that is not a bare unsigned integer); those messages take the general path.
    """
    bounds = {name: (low, high) for name, low, high in range_checks}
    steps = []
    counter = None
    for f in fields:
        base = f.conversion
        if isinstance(base, NamedSignalConversion):
            base = base._conversion
        low, high = bounds.get(f.name, (-math.inf, math.inf))
        if spec is not None and f.name in (spec.crc_signal, spec.counter_signal):
            if not (f.unit and f.low == 0 and f.choices is None):
                return None, None
            if f.name == spec.counter_signal:
                counter = (f.start, f.mask, low, high)
            elif f.name in bounds:
                return None, None
            continue
        names = None
        if f.name in choice_signals:
            # Decoded to the entry's name; a raw value without one is a RangeError (general
            # path), as is a plain-string entry: cantools gives it back as is, not named.
            choices = f.choices or {}
            names = {k: v.name for k, v in choices.items() if isinstance(v, NamedSignalValue)}
        scale: float | None
        if type(base) is IdentityConversion:
            scale, offset = None, 0.0
        else:
            # LinearConversion and LinearIntegerConversion: raw_to_scaled's arithmetic.
            linear = cast("LinearConversion | LinearIntegerConversion", base)
            scale, offset = linear.scale, linear.offset
        wrap = f.high if f.signed else f.mask
        steps.append((f.name, f.start, f.mask, wrap, scale, offset, names, low, high))
    return tuple(steps), counter
