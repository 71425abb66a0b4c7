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

The source is typed, for mypyc: a value is tested for its exact class (``type(v) is float``,
never ``isinstance``: a bool or a subclass takes the full path) and each class has a branch of
its own, so that compiled, a float is compared and scaled as a C double and an int against
integer bounds. The same text runs two ways. At run time, for any database, it is exec'd
(each function is made by a factory whose parameters are the non-literal constants). At build
time, ``make`` (:mod:`tools.native.compiled`) writes :func:`module_source` of ``dbc/brake.dbc``
into the build directory and compiles it: :data:`BUILT_MODULE` holds the same factories,
keyed by the SHA-256 of their text, and :func:`built_factories` hands them to the codecs of
that database only. Either way a factory of a given text is called with the same constants.

The E2E Profile 1 CRC of the common layout (CRC in byte 0, data-id modes ``BOTH``, ``ALT``
and ``LOW``) is computed with the ``autosar-e2e`` package's CRC-8 routine (C), chained from
the CRC of the data id, which is constant per message: the same value as ``e2e_p01_protect``
and ``e2e_p01_check`` give, for a third of their call cost. Other layouts call the Profile 1
functions themselves (:mod:`dbc.e2e`).
"""

from __future__ import annotations

import functools
import hashlib
import math
import types
from collections.abc import Callable, Mapping, Sequence
from typing import Any

import e2e.crc
import e2e.p01
from cantools.database.can import Database

from dbc import e2e as dbc_e2e
from dbc.database import source_sha256
from dbc.frame import Frame
from dbc.table import DecodeStep, EncodeStep, Entry, entry_for

__all__ = [
    "BUILT_MODULE",
    "FastDecode",
    "FastEncode",
    "built_factories",
    "decoder_for",
    "encoder_for",
    "module_source",
    "p01_start",
    "unit_key",
]

#: The module the build compiles from :func:`module_source` of ``dbc/brake.dbc`` (served by
#: :mod:`tools.native.loader` from the build directory; never a file of the source tree).
BUILT_MODULE = "dbc_built_codec"

# (signals, counter) -> Frame, or None: take the codec's full path. As the factories declare it:
# any counter (the function checks it).
FastEncode = Callable[[dict[str, Any], object], object]
# payload -> Decoded, or None: take the codec's full path.
FastDecode = Callable[[bytes], object]

_CRC_XOR = 0xFF
# Modes whose data-id contribution is a constant (or one of two, by counter parity) CRC prefix.
_CHAINED_MODES = (
    e2e.p01.E2E_P01_DATAID_BOTH,
    e2e.p01.E2E_P01_DATAID_ALT,
    e2e.p01.E2E_P01_DATAID_LOW,
)
# Profile 1 treats alive counter 15 as invalid: e2e_p01_check fails on it whatever the CRC.
_INVALID_COUNTER = 0x0F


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
    """Lines of one generated function and the non-literal constants it closes over.

    The constants are the parameters of the function's factory, each with its type, so that
    the same text runs exec'd (:func:`_exec_factory`) and compiled (:func:`module_source`).
    """

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.constants: dict[str, tuple[object, str]] = {}

    def add(self, indent: int, line: str) -> None:
        self.lines.append("    " * indent + line)

    def block(self, text: str) -> None:
        """Lines already indented (those of an f-string), after its leading newline."""
        self.lines.append(text[1:])

    def constant(self, prefix: str, value: object, annotation: str) -> str:
        """A literal for an exact number, else a parameter of type `annotation` bound to
        `value`."""
        if value.__class__ is int or value.__class__ is bool:
            return repr(value)
        if value.__class__ is float and math.isfinite(value):
            return repr(value)  # repr() of a float reads back as the same float
        name = f"{prefix}{len(self.constants)}"
        self.constants[name] = (value, annotation)
        return name

    def construct(self, indent: int, target: str, cls: type[Any], args: Sequence[str]) -> None:
        """A line setting `target` to ``cls(*args)``: one call of the class (a value class of
        :mod:`dbc.frame`, which the build compiles to a native class)."""
        make = self.constant("cls_", cls, "Callable[..., Any]")
        self.add(indent, f"{target} = {make}({', '.join(args)})")

    def unit(self, function: str, returns: str) -> str:
        """The factory's source: ``def _factory(constants...)`` returning `function`."""
        names = sorted(self.constants)
        params = ", ".join(f"{n}: {self.constants[n][1]}" for n in names)
        body = "\n".join(self.lines)
        return f"def _factory({params}) -> {returns}:\n{body}\n    return {function}\n"

    def build(self, unit: str, compiled: Mapping[str, Callable[..., Any]] | None) -> Any:
        """The function of `unit`: the compiled factory of that very text, if `compiled` has
        one, else the text exec'd; called with the constants."""
        factory = None if compiled is None else compiled.get(unit_key(unit))
        if factory is None:
            factory = _exec_factory(unit)
        return factory(*(self.constants[n][0] for n in sorted(self.constants)))


def built_factories(database: Database) -> Mapping[str, Callable[..., Any]] | None:
    """The compiled factories for `database`, None where it has none.

    Only for the database :func:`dbc.load_database` read from the very DBC file the build
    generated :data:`BUILT_MODULE` from (the file's SHA-256, :func:`dbc.database.source_sha256`,
    against the module's ``DBC_SHA256``); any other database (a user's file, a modified copy)
    and a process without the build (none made, stale, or ``BRAKE_INTERPRETED=1``: the
    loader then serves no compiled module) get None: their functions are exec'd. Even then a
    factory is used only for a text it was compiled from (:func:`unit_key`).
    """
    digest = source_sha256(database)
    if digest is None:
        return None
    module = _built_module()
    if module is None or getattr(module, "DBC_SHA256", None) != digest:
        return None
    factories: Mapping[str, Callable[..., Any]] = module.FACTORIES
    return factories


@functools.cache
def _built_module() -> types.ModuleType | None:
    # Not on sys.path: only the build's finder (tools/native/loader.py) serves it, while the
    # build is usable; the name is BUILT_MODULE's (tests/test_boundaries.py holds them equal).
    try:
        import dbc_built_codec  # type: ignore[import-not-found]
    except ImportError:
        return None
    module: types.ModuleType = dbc_built_codec
    return module


def unit_key(unit: str) -> str:
    """What identifies a generated factory: the SHA-256 of its text."""
    return hashlib.sha256(unit.encode("utf-8")).hexdigest()


# Exec'd, a unit's annotations stay strings: nothing of the typing names is needed at run time.
_FUTURE = "from __future__ import annotations\n"


@functools.cache
def _exec_factory(unit: str) -> Callable[..., Any]:
    # Codecs of one DBC generate the same source: compile it once per process.
    namespace: dict[str, Any] = {}
    exec(compile(_FUTURE + unit, "<dbc.specialise>", "exec"), namespace)
    return namespace["_factory"]  # type: ignore[no-any-return]


def _crc_lines(src: _Source, indent: int, spec: dbc_e2e.E2ESpec, tail: str) -> str:
    """Lines computing the Profile 1 CRC of the bytes `tail` (bytes 1..); returns its name."""
    crc8 = src.constant("crc8_", e2e.crc.calculate_crc8, "Callable[[bytes, int, bool], int]")
    if spec.data_id_mode == e2e.p01.E2E_P01_DATAID_ALT:
        even = p01_start(spec.data_id, spec.data_id_mode, 0)
        odd = p01_start(spec.data_id, spec.data_id_mode, 1)
        start = f"({even}, {odd})[{tail}[0] & 1]"  # the counter's parity picks the id byte
    else:
        start = repr(p01_start(spec.data_id, spec.data_id_mode, 0))
    src.add(indent, f"crc = {crc8}({tail}, {start}, False) ^ {_CRC_XOR}")
    return "crc"


def _int_range(v: str, low: float, high: float) -> str:
    """A test true for an ``int`` `v` exactly when ``low <= v <= high``, on ints only.

    Python compares an int with a float exactly; the integer bounds ceil(low) and floor(high)
    give the same answer without converting `v` to a float (which a compiled comparison would
    do, overflowing on a huge int). "True" and "False" where every int passes or none does.
    """
    if math.isnan(low) or math.isnan(high) or low == math.inf or high == -math.inf:
        return "False"
    parts = [] if low == -math.inf else [repr(math.ceil(low))]
    parts.append(v)
    if high != math.inf:
        parts.append(repr(math.floor(high)))
    return "True" if len(parts) == 1 else " <= ".join(parts)


def _range_check_lines(src: _Source, indent: int, test: str, action: str) -> None:
    """``if not (test): action``, with the constant tests folded."""
    if test == "True":
        return
    if test == "False":
        src.add(indent, action)
        return
    src.add(indent, f"if not {test}:")
    src.add(indent + 1, action)


def encoder_for(
    entry: Entry, compiled: Mapping[str, Callable[..., Any]] | None = None
) -> FastEncode | None:
    """The generated fast encode of `entry`, None if it has no fast path.

    :meth:`.Codec.encode` of the common case, a plain ``dict`` of signals, in one pass: the
    same checks in the same order as :meth:`.Codec._encode_general`, and the same bytes as
    cantools would give (:func:`.layout.pack`). None (the full path) unless the dict holds
    exactly the message's inputs, and for anything unusual (an ``int`` subclass or a ``bool``
    as counter or value, a value cantools converts otherwise, a raw value that does not fit).
    The values are fetched before anything is checked, so a missing signal is reported as
    such, not as the failed check of another. (``tests/dbc/test_dbc_specialise.py`` holds the
    same steps interpreted from the plan, as the reference.) `compiled`: the build's factories
    (:func:`unit_key` -> factory), used for a text found there.
    """
    src = encoder_source(entry)
    if src is None:
        return None
    encode: FastEncode = src.build(src.unit("encode", _ENCODE_TYPE), compiled)
    return encode


# The generated functions' types, as their factories declare them.
_ENCODE_TYPE = "Callable[[dict[str, object], object], object]"
_DECODE_TYPE = "Callable[[object], object]"


def encoder_source(entry: Entry) -> _Source | None:
    """The source of :func:`encoder_for`'s function, None if `entry` has no fast encode."""
    plan = entry.plan
    if plan is None:
        return None
    spec = entry.e2e
    src = _Source()
    message = src.constant("message_", entry.name, "str")
    src.add(1, "def encode(signals: dict[str, object], counter: object) -> object:")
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
        # type() is the exact class (a bool or an int subclass is not int): the full path.
        src.add(2, "if type(counter) is not int:")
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
        protect = src.constant("protect_", dbc_e2e.protect, "Callable[[Any, bytearray], None]")
        e2e_spec = src.constant("spec_", spec, "Any")
        src.add(2, f"buffer = bytearray(packed.to_bytes({entry.length}, 'little'))")
        src.add(2, f"{protect}({e2e_spec}, buffer)")
        src.add(2, "data = bytes(buffer)")
    src.construct(2, "frame", Frame, [repr(entry.frame_id), "data", repr(entry.extended)])
    src.add(2, "return frame")
    return src


def _zero_shift(offset: float, scale: float) -> bool:
    """True if ``(value - offset) / scale`` is ``value / scale`` for every int or float value.

    An int 0 subtracts nothing; a float 0.0 turns an int value into its float, which a true
    division by a float scale does anyway (only the sign of a zero may differ, which round()
    does not see).
    """
    return offset == 0 and (offset.__class__ is int or scale.__class__ is float)


def _encode_step_lines(src: _Source, i: int, step: EncodeStep, message: str) -> None:
    """One input of the fast encode (one :data:`.EncodeStep` of the plan), as generated lines.

    A float and an int value (their exact classes) take branches of their own, so that each
    has its own type where compiled: a float is compared and scaled as a C double, an int
    against integer bounds (:func:`_int_range`).
    """
    (
        _name, low, high, check, scale, offset, unit, identity, conversion, names,
        start, mask, raw_low, raw_high,
    ) = step  # fmt: skip
    v = f"v{i}"
    checker = src.constant("check_", check.check, "Callable[[str, object], None]")
    convert = None
    if scale is not None:
        shifted = (
            v
            if _zero_shift(offset, scale)
            else f"({v} - {src.constant('offset_', offset, 'float')})"
        )
        float_raw = int_raw = f"round({shifted} / {src.constant('scale_', scale, 'float')})"
    else:
        if identity:
            float_raw = f"round({v})"  # IdentityConversion's numeric_scaled_to_raw
        else:
            scaled_to_raw = conversion.numeric_scaled_to_raw  # type: ignore[attr-defined]
            convert = src.constant("to_raw_", scaled_to_raw, "Callable[[object], object]")
            float_raw = f"{convert}({v})"
        int_raw = v if unit else float_raw
    low_ = src.constant("low_", low, "float")
    high_ = src.constant("high_", high, "float")
    # Within [raw_low, raw_high] a non-negative raw value is its own field bits.
    bits = "raw" if raw_low >= 0 and raw_high <= mask else f"(raw & {mask})"
    shift = f" << {start}" if start else ""
    raises = f"{checker}({message}, {v})  # raises unless a value-table raw value"
    for keyword, cls, test, to_raw in (
        ("if", "float", f"{low_} <= {v} <= {high_}", float_raw),
        ("elif", "int", _int_range(v, low, high), int_raw),
    ):
        src.add(2, f"{keyword} type({v}) is {cls}:")
        _range_check_lines(src, 3, test, raises)
        if convert is not None and to_raw != v:
            # Whatever the conversion returns: only an int is a raw value here.
            src.add(3, f"converted = {to_raw}")
            src.add(3, "if type(converted) is not int:")
            src.add(4, "return None")
            src.add(3, "raw = converted")
        else:
            src.add(3, f"raw = {to_raw}")
    if names is not None:
        src.block(
            f"""
        elif type({v}) is str:
            named = {src.constant("names_", names, "dict[str, int]")}.get({v})
            if named is None:
                {checker}({message}, {v})  # raises: no such value-table entry
                return None
            raw = named"""
        )
    src.block(
        f"""
        else:
            return None
        if not {raw_low} <= raw <= {raw_high}:
            return None
        packed |= {bits}{shift}"""
    )


def decoder_for(
    entry: Entry, decoded: type[Any], compiled: Mapping[str, Callable[..., Any]] | None = None
) -> FastDecode | None:
    """The generated fast decode of `entry`'s payload, None if it has no fast path.

    Same as :meth:`.Codec.decode` after the id lookup: None (the full path, which raises the
    precise error or decodes the general way) for a payload that is not exactly ``bytes``, a
    wrong length, a failed E2E check, a value out of range or outside its value table, an
    invalid counter. `decoded`: the class built as ``decoded(name, signals,
    counter)``; `compiled` as in :func:`encoder_for`.
    """
    src = decoder_source(entry, decoded)
    if src is None:
        return None
    decode: FastDecode = src.build(src.unit("decode", _DECODE_TYPE), compiled)
    return decode


def decoder_source(entry: Entry, decoded: type[Any]) -> _Source | None:
    """The source of :func:`decoder_for`'s function, None if `entry` has no fast decode."""
    plan = entry.decode_plan
    if plan is None:
        return None
    spec = entry.e2e
    src = _Source()
    src.add(1, "def decode(data: object) -> object:")
    src.add(2, "if type(data) is not bytes:")
    src.add(3, "return None")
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
            check = src.constant("check_", dbc_e2e.check, "Callable[[Any, bytes], bool]")
            src.add(2, f"if not {check}({src.constant('spec_', spec, 'Any')}, data):")
        src.add(3, "return None")
    src.add(2, "bits = int.from_bytes(data, 'little')")
    for i, step in enumerate(plan):
        _decode_step_lines(src, i, step)
    values = ", ".join(f"{step[0]!r}: x{i}" for i, step in enumerate(plan))
    # Declared: each value keeps its own class (an int stays an int beside a float).
    src.add(2, f"signals: dict[str, object] = {{{values}}}")
    counter = "None"
    if entry.decode_counter is not None:
        start, mask, low, high = entry.decode_counter
        src.add(2, f"counter = (bits >> {start}) & {mask}")
        _range_check_lines(src, 2, _int_range("counter", low, high), "return None")
        counter = "counter"
    name = src.constant("name_", entry.name, "str")
    src.construct(2, "result", decoded, [name, "signals", counter])
    src.add(2, "return result")
    return src


def _decode_step_lines(src: _Source, i: int, step: DecodeStep) -> None:
    """One signal of the fast decode (one :data:`.DecodeStep` of the plan), as generated lines."""
    _name, start, mask, wrap, scale, offset, names, low, high = step
    r, x = f"r{i}", f"x{i}"
    src.add(2, f"{r} = (bits >> {start}) & {mask}" if start else f"{r} = bits & {mask}")
    if wrap < mask:  # a signed field: two's complement
        src.add(2, f"if {r} > {wrap}:")
        src.add(3, f"{r} -= {mask + 1}")
    if names is not None:
        src.add(2, f"{x} = {src.constant('names_', names, 'dict[int, str]')}.get({r})")
        src.add(2, f"if {x} is None:")
        src.add(3, "return None")
        return
    if scale is None:
        src.add(2, f"{x} = {r}")
        integral = True
    else:
        scale_ = src.constant("scale_", scale, "float")
        if offset == 0 and scale > 0 and (offset.__class__ is int or scale.__class__ is float):
            # raw * scale is never -0.0 for scale > 0, so adding this zero changes neither the
            # value nor its type.
            src.add(2, f"{x} = {r} * {scale_}")
            integral = scale.__class__ is int
        else:
            src.add(2, f"{x} = {r} * {scale_} + {src.constant('offset_', offset, 'float')}")
            integral = scale.__class__ is int and offset.__class__ is int
    if low == -math.inf and high == math.inf:
        return  # a finite number always passes
    if integral:
        test = _int_range(x, low, high)
    else:
        test = (
            f"{src.constant('low_', low, 'float')} <= {x} <= {src.constant('high_', high, 'float')}"
        )
    _range_check_lines(src, 2, test, "return None")


def module_source(database: Database, dbc_sha256: str) -> str:
    """The build's module of `database`'s generated functions (:data:`BUILT_MODULE`).

    Every message's encode and decode factory, the very text :func:`encoder_for` and
    :func:`decoder_for` generate and exec at run time, under a name of its own, typed for
    mypyc; ``FACTORIES`` maps each text's :func:`unit_key` to it, ``DBC_SHA256`` is the hash
    of the DBC file they were generated from.
    """
    from dbc.codec import Decoded  # the codec imports this module

    units: list[str] = []
    for message in database.messages:
        entry = entry_for(database, message)
        for src, returns in (
            (encoder_source(entry), _ENCODE_TYPE),
            (decoder_source(entry, Decoded), _DECODE_TYPE),
        ):
            if src is not None:
                function = "encode" if returns == _ENCODE_TYPE else "decode"
                units.append(src.unit(function, returns))
    lines = [
        '"""Generated by dbc.specialise.module_source from a DBC file: do not edit."""',
        "",
        _FUTURE.strip(),
        "",
        "from collections.abc import Callable",
        "from typing import Any",
        "",
        f"DBC_SHA256 = {dbc_sha256!r}",
        "",
    ]
    keys = []
    for index, unit in enumerate(units):
        lines += ["", unit.replace("def _factory(", f"def factory_{index}(", 1)]
        keys.append(f"    {unit_key(unit)!r}: factory_{index},")
    lines += ["", "FACTORIES: dict[str, Callable[..., Any]] = {", *keys, "}", ""]
    return "\n".join(lines)
