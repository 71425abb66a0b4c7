"""Per-message encode and decode functions, generated from the codec's plans.

:meth:`.Codec.encode` and :meth:`.Codec.decode` run once per frame and per receiving node; the
per-message plans (:mod:`dbc.table`) would cost most of their time being interpreted
(unpacking one tuple per signal, testing which conversion applies). Here each message's plan
is turned once into straight-line Python source, with its constants as literals, so that a
call does only the arithmetic and checks that message needs, in the same order and with the
same results as the codec's general path.

A generated function returns None wherever it is unsure: the codec then takes its full path,
which raises the precise error or builds the result the general way. Nothing here raises a
codec error by itself, except through the :meth:`.EncodeCheck.check` call the general path
makes too.

The E2E Profile 1 CRC of the common layout (CRC in byte 0, data-id modes ``BOTH``, ``ALT``
and ``LOW``) is computed with the ``autosar-e2e`` package's CRC-8 routine, chained from the
CRC of the data id, which is constant per message: the same value as ``e2e_p01_protect`` and
``e2e_p01_check`` give, for a third of their call cost. Other layouts call the Profile 1
functions themselves (:mod:`dbc.e2e`).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import types
from collections.abc import Callable, Mapping
from typing import Any, TypeVar

import e2e.crc
import e2e.p01

from dbc import e2e as dbc_e2e
from dbc.frame import Frame
from dbc.table import DecodeStep, EncodeStep, Entry

__all__ = [
    "FastDecode",
    "FastEncode",
    "decoder_for",
    "encoder_for",
    "new_frame",
    "p01_start",
    "slots_constructor",
]

# (signals, counter) -> Frame, or None: take the codec's full path.
FastEncode = Callable[[Mapping[str, Any], "int | None"], "Frame | None"]
# payload -> Decoded, or None: take the codec's full path.
FastDecode = Callable[[bytes], Any]

_CRC_XOR = 0xFF
# Modes whose data-id contribution is a constant (or one of two, by counter parity) CRC prefix.
_CHAINED_MODES = (
    e2e.p01.E2E_P01_DATAID_BOTH,
    e2e.p01.E2E_P01_DATAID_ALT,
    e2e.p01.E2E_P01_DATAID_LOW,
)
# Profile 1 treats alive counter 15 as invalid: e2e_p01_check fails on it whatever the CRC.
_INVALID_COUNTER = 0x0F

_T = TypeVar("_T")


def slots_constructor(cls: type[_T]) -> Callable[..., _T]:
    """``cls(*values)``, every field given in order, without the dataclass's ``__init__``.

    A frozen dataclass's ``__init__`` sets each field through ``object.__setattr__`` by name;
    the slots' own descriptors set them directly, at half the cost. The result is the same
    object in every way (type, fields, equality, hash, repr); the arguments must already be
    valid field values. Refused (``TypeError``, when the constructor is made): a class that is
    not a slotted dataclass, one with a field outside ``__init__``, and one with a
    ``__post_init__``, whose checks or derived fields this would skip.
    """
    if not (isinstance(cls, type) and dataclasses.is_dataclass(cls)):
        raise TypeError(f"{cls!r} is not a dataclass")
    if hasattr(cls, "__post_init__"):
        raise TypeError(f"{cls.__name__} has a __post_init__: construct it with its __init__")
    names = []
    for f in dataclasses.fields(cls):
        if not f.init or not isinstance(cls.__dict__.get(f.name), types.MemberDescriptorType):
            raise TypeError(f"{cls.__name__}.{f.name} is not a slot set by __init__")
        if f.name.startswith("_sc_"):
            raise TypeError(f"{cls.__name__}.{f.name}: the _sc_ prefix is the constructor's own")
        names.append(f.name)
    # The callables as globals of the generated function, not closure cells: as fast as a
    # module-level function (a cell costs a few percent of the call).
    namespace: dict[str, Any] = {"_sc_new": object.__new__, "_sc_cls": cls}
    lines = [f"def make({', '.join(names)}):", "    _sc_obj = _sc_new(_sc_cls)"]
    for i, n in enumerate(names):
        namespace[f"_sc_set{i}"] = cls.__dict__[n].__set__
        lines.append(f"    _sc_set{i}(_sc_obj, {n})")
    lines.append("    return _sc_obj")
    exec(compile("\n".join(lines) + "\n", "<dbc.specialise>", "exec"), namespace)
    make: Callable[..., _T] = namespace["make"]
    make.__name__ = make.__qualname__ = f"new_{cls.__name__}"
    return make


#: ``Frame(arbitration_id, data, is_extended_id)`` at half the cost (:func:`slots_constructor`).
new_frame: Callable[[int, bytes, bool], Frame] = slots_constructor(Frame)


def p01_start(data_id: int, data_id_mode: int, counter: int) -> int:
    """The CRC-8 after the data id, the start value of Profile 1's CRC over the payload.

    As ``E2E_P01Protect``: a chain started from 0xFF (not a first call), fed the data id's low
    byte, then its high byte (``BOTH``); only the low byte (``LOW``); the low byte for an even
    counter and the high byte for an odd one (``ALT``).
    """
    low, high = data_id & 0xFF, data_id >> 8
    if data_id_mode == e2e.p01.E2E_P01_DATAID_BOTH:
        head = bytes((low, high))
    elif data_id_mode == e2e.p01.E2E_P01_DATAID_LOW:
        head = bytes((low,))
    elif data_id_mode == e2e.p01.E2E_P01_DATAID_ALT:
        head = bytes((high if counter & 1 else low,))
    else:
        raise ValueError(f"data-id mode {data_id_mode} has no constant CRC prefix")
    return int(e2e.crc.calculate_crc8(head, 0xFF, False))


def _chained(spec: dbc_e2e.E2ESpec | None, length: int) -> bool:
    """True if the CRC of `spec` is computed here (byte 0, over bytes 1..data_length-1)."""
    return (
        spec is not None
        and spec.offset == 0
        and spec.length == length
        and 2 <= spec.data_length <= length
        and spec.data_id_mode in _CHAINED_MODES
    )


class _Source:
    """Lines of one generated function and the non-literal constants it closes over."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.constants: dict[str, object] = {}

    def add(self, indent: int, line: str) -> None:
        self.lines.append("    " * indent + line)

    def block(self, text: str) -> None:
        """Lines already indented (those of an f-string), after its leading newline."""
        self.lines.append(text[1:])

    def constant(self, prefix: str, value: object) -> str:
        """A literal for an exact number, else a name bound to `value` in the closure."""
        if value.__class__ is int or value.__class__ is bool:
            return repr(value)
        if value.__class__ is float and math.isfinite(value):
            return repr(value)  # repr() of a float reads back as the same float
        name = f"{prefix}{len(self.constants)}"
        self.constants[name] = value
        return name

    def build(self, function: str) -> Callable[..., Any]:
        names = sorted(self.constants)
        body = "\n".join(self.lines)
        factory = _factory(f"def _factory({', '.join(names)}):\n{body}\n    return {function}\n")
        return factory(*(self.constants[n] for n in names))  # type: ignore[no-any-return]


@functools.cache
def _factory(source: str) -> Callable[..., Any]:
    # Codecs of one DBC generate the same source: compile it once per process.
    namespace: dict[str, Any] = {}
    exec(compile(source, "<dbc.specialise>", "exec"), namespace)
    return namespace["_factory"]  # type: ignore[no-any-return]


def _crc_lines(src: _Source, indent: int, spec: dbc_e2e.E2ESpec, tail: str) -> str:
    """Lines computing the Profile 1 CRC of the bytes `tail` (bytes 1..); returns its name."""
    crc8 = src.constant("crc8_", e2e.crc.calculate_crc8)
    if spec.data_id_mode == e2e.p01.E2E_P01_DATAID_ALT:
        even = p01_start(spec.data_id, spec.data_id_mode, 0)
        odd = p01_start(spec.data_id, spec.data_id_mode, 1)
        start = f"({even}, {odd})[{tail}[0] & 1]"  # the counter's parity picks the id byte
    else:
        start = repr(p01_start(spec.data_id, spec.data_id_mode, 0))
    src.add(indent, f"crc = {crc8}({tail}, {start}, False) ^ {_CRC_XOR}")
    return "crc"


def encoder_for(entry: Entry) -> FastEncode | None:
    """The generated fast encode of `entry`, None if it has no fast path.

    :meth:`.Codec.encode` of the common case, a plain ``dict`` of signals, in one pass: the
    same checks in the same order as :meth:`.Codec._encode_general`, and the same bytes as
    cantools would give (:func:`.layout.pack`). None (the full path) unless the dict holds
    exactly the message's inputs, and for anything unusual (an ``int`` subclass as counter, a
    value cantools converts otherwise, a raw value that does not fit). The values are fetched
    before anything is checked, so a missing signal is reported as such, not as the failed
    check of another. (``tests/dbc/test_dbc_specialise.py`` holds the same steps interpreted
    from the plan, as the reference.)
    """
    plan = entry.plan
    if plan is None:
        return None
    spec = entry.e2e
    src = _Source()
    message = src.constant("message_", entry.name)
    src.add(1, "def encode(signals, counter):")
    src.add(2, f"if len(signals) != {len(plan)}:")
    src.add(3, "return None")
    src.add(2, "try:")
    for i, step in enumerate(plan):
        src.add(3, f"v{i} = signals[{step[0]!r}]")
    src.add(2, "except KeyError:")
    src.add(3, "return None")
    if spec is None:
        src.add(2, "if counter is not None:")
        src.add(3, "return None")
        src.add(2, "packed = 0")
    else:
        counter_field = entry.counter_field
        if counter_field is None:
            return None
        src.add(2, "if counter.__class__ is not int:")
        src.add(3, "return None")
        src.add(2, f"packed = (counter % {spec.counter_modulus}) << {counter_field.start}")
    for i, step in enumerate(plan):
        _encode_step_lines(src, i, step, message)
    if spec is None:
        src.add(2, f"data = packed.to_bytes({entry.length}, 'little')")
    elif _chained(spec, entry.length):
        # Byte 0 is the CRC over bytes 1..data_length-1 (the payload's CRC byte is never sent
        # as packed; the bytes after data_length are a secured message's SecOC fields, 0 here).
        src.add(2, "body = packed >> 8")
        src.add(2, f"tail = body.to_bytes({entry.length - 1}, 'little')")
        covered = "tail" if spec.data_length == entry.length else f"tail[:{spec.data_length - 1}]"
        crc = _crc_lines(src, 2, spec, covered)
        src.add(2, f"data = (body << 8 | {crc}).to_bytes({entry.length}, 'little')")
    else:
        protect = src.constant("protect_", dbc_e2e.protect)
        e2e_spec = src.constant("spec_", spec)
        src.add(2, f"buffer = bytearray(packed.to_bytes({entry.length}, 'little'))")
        src.add(2, f"{protect}({e2e_spec}, buffer)")
        src.add(2, "data = bytes(buffer)")
    frame = src.constant("new_frame_", new_frame)
    src.add(2, f"return {frame}({entry.frame_id}, data, {entry.extended!r})")
    encode: FastEncode = src.build("encode")
    return encode


def _zero_shift(offset: float, scale: float) -> bool:
    """True if ``(value - offset) / scale`` is ``value / scale`` for every int or float value.

    An int 0 subtracts nothing; a float 0.0 turns an int value into its float, which a true
    division by a float scale does anyway (only the sign of a zero may differ, which round()
    does not see).
    """
    return offset == 0 and (offset.__class__ is int or scale.__class__ is float)


def _encode_step_lines(src: _Source, i: int, step: EncodeStep, message: str) -> None:
    """One input of the fast encode (one :data:`.EncodeStep` of the plan), unrolled."""
    (
        _name, low, high, check, scale, offset, unit, identity, conversion, names,
        start, mask, raw_low, raw_high,
    ) = step  # fmt: skip
    v = f"v{i}"
    checker = src.constant("check_", check.check)
    if scale is not None:
        shifted = v if _zero_shift(offset, scale) else f"({v} - {src.constant('offset_', offset)})"
        to_raw = f"round({shifted} / {src.constant('scale_', scale)})"
    else:
        if identity:
            general = f"round({v})"  # IdentityConversion's numeric_scaled_to_raw
        else:
            scaled_to_raw = conversion.numeric_scaled_to_raw  # type: ignore[attr-defined]
            general = f"{src.constant('to_raw_', scaled_to_raw)}({v})"
        to_raw = f"{v} if cls is int else {general}" if unit else general
    low_, high_ = src.constant("low_", low), src.constant("high_", high)
    # Within [raw_low, raw_high] a non-negative raw value is its own field bits.
    bits = "raw" if raw_low >= 0 and raw_high <= mask else f"(raw & {mask})"
    shift = f" << {start}" if start else ""
    src.block(
        f"""
        cls = {v}.__class__
        if cls is float or cls is int:
            if not {low_} <= {v} <= {high_}:
                {checker}({message}, {v})  # raises unless a value-table raw value
            raw = {to_raw}"""
    )
    if names is not None:
        src.block(
            f"""
        elif cls is str:
            raw = {src.constant("names_", names)}.get({v})
            if raw is None:
                {checker}({message}, {v})  # raises: no such value-table entry
                return None"""
        )
    src.block(
        f"""
        else:
            return None
        if raw.__class__ is not int or not {raw_low} <= raw <= {raw_high}:
            return None
        packed |= {bits}{shift}"""
    )


def decoder_for(entry: Entry, make_decoded: Callable[..., Any]) -> FastDecode | None:
    """The generated fast decode of `entry`'s payload, None if it has no fast path.

    Same as :meth:`.Codec.decode` after the id lookup: None (the full path, which raises the
    precise error or decodes the general way) for a wrong length, a failed E2E check, a value
    out of range or outside its value table, an invalid counter.
    """
    plan = entry.decode_plan
    if plan is None:
        return None
    spec = entry.e2e
    src = _Source()
    src.add(1, "def decode(data):")
    src.add(2, f"if len(data) != {entry.length}:")
    src.add(3, "return None")
    if spec is not None:
        if _chained(spec, entry.length):
            covered = (
                "data[1:]" if spec.data_length == entry.length else f"data[1:{spec.data_length}]"
            )
            crc = _crc_lines(src, 2, spec, covered)
            src.add(2, f"if data[0] != {crc} or (data[1] & 0x0F) == {_INVALID_COUNTER}:")
        else:
            check = src.constant("check_", dbc_e2e.check)
            src.add(2, f"if not {check}({src.constant('spec_', spec)}, data):")
        src.add(3, "return None")
    src.add(2, "bits = int.from_bytes(data, 'little')")
    for i, step in enumerate(plan):
        _decode_step_lines(src, i, step)
    values = ", ".join(f"{step[0]!r}: x{i}" for i, step in enumerate(plan))
    counter = "None"
    if entry.decode_counter is not None:
        start, mask, low, high = entry.decode_counter
        src.add(2, f"counter = (bits >> {start}) & {mask}")
        low_c, high_c = src.constant("low_", low), src.constant("high_", high)
        src.add(2, f"if not {low_c} <= counter <= {high_c}:")
        src.add(3, "return None")
        counter = "counter"
    make = src.constant("make_decoded_", make_decoded)
    name = src.constant("name_", entry.name)
    src.add(2, f"return {make}({name}, {{{values}}}, {counter})")
    decode: FastDecode = src.build("decode")
    return decode


def _decode_step_lines(src: _Source, i: int, step: DecodeStep) -> None:
    """One signal of the fast decode (one :data:`.DecodeStep` of the plan), unrolled."""
    _name, start, mask, wrap, scale, offset, names, low, high = step
    r, x = f"r{i}", f"x{i}"
    src.add(2, f"{r} = (bits >> {start}) & {mask}" if start else f"{r} = bits & {mask}")
    if wrap < mask:  # a signed field: two's complement
        src.add(2, f"if {r} > {wrap}:")
        src.add(3, f"{r} -= {mask + 1}")
    if names is not None:
        src.add(2, f"{x} = {src.constant('names_', names)}.get({r})")
        src.add(2, f"if {x} is None:")
        src.add(3, "return None")
        return
    if scale is None:
        src.add(2, f"{x} = {r}")
    elif offset == 0 and scale > 0 and (offset.__class__ is int or scale.__class__ is float):
        # raw * scale is never -0.0 for scale > 0, so adding this zero changes neither the
        # value nor its type.
        src.add(2, f"{x} = {r} * {src.constant('scale_', scale)}")
    else:
        scaled = f"{r} * {src.constant('scale_', scale)} + {src.constant('offset_', offset)}"
        src.add(2, f"{x} = {scaled}")
    if low == -math.inf and high == math.inf:
        return  # a finite number always passes
    src.add(2, f"if not {src.constant('low_', low)} <= {x} <= {src.constant('high_', high)}:")
    src.add(3, "return None")
