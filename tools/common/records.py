"""Typed result records: frozen dataclasses that write, read and describe their own JSON.

Every results file of the tools (``results.json`` of ``brake-study`` and ``brake-jitter``,
``benchmarks.json`` of ``brake-bench``) is a tree of :class:`Record` subclasses. A record is
the single source of its JSON form:

- :meth:`Record.to_json` gives the JSON object, keys in field order (the file's order), values
  passed through unchanged (an ``int`` stays an ``int``, a float is written by :mod:`json` as
  before), a field holding :data:`ABSENT` left out (unlike ``None``, written ``null``);
- :meth:`Record.from_json` (and :func:`load` for a file) builds the record back, checking
  every key and type, and raises :class:`RecordError` naming the path of the first bad value
  (``runs[3].chattering_steady.torque.rms_hf_hann_nm: expected a number, got 'x'``);
- :mod:`tools.common.records_schema` describes it (JSON Schema 2020-12, and the field tables
  of ``docs/RESULTS.md``) from the field types and their doc comments.

A new record (pattern): plain annotations, each documented by a ``#:`` doc comment (the
Sphinx convention: on the field's line, or on the lines just above it), which the schema and
the reference read from the source::

    @dataclass(frozen=True, slots=True)
    class CarRun(Record):
        \"\"\"One stop of the car study (first paragraph: the schema's description).\"\"\"

        key: str  #: run name, unique in the file
        distance_m: float  #: stopping distance to 4 km/h [m]
        #: only when ... (a longer text: on the lines above the field)
        note: str | Absent = ABSENT

Supported field types: ``bool``, ``int``, ``float`` (an ``int`` is a number too), ``str``,
``None``, ``Literal`` of strings, ``list[T]``, ``tuple[T, ...]`` (written as a list),
``dict[str, T]``, another :class:`Record`, unions of these, :data:`Absent` (the key may be
missing) and :data:`JsonValue` (any JSON value, not checked further). How a field is written,
when not as its own key: ``Annotated[R, INLINE]`` (record R's fields written into this
object), ``Annotated[T | None, EMPTY_WHEN_NONE]`` (``None`` written ``{}``, a shape older files
have), ``Annotated[T, JsonKey("p99.9")]`` (a key that is no Python name).
"""

from __future__ import annotations

import dataclasses
import enum
import json
import types
import typing
from collections.abc import Callable
from functools import cache
from pathlib import Path
from typing import (
    Annotated,
    Any,
    ClassVar,
    Final,
    Literal,
    TypeVar,
    Union,
    cast,
    get_args,
    get_origin,
)

from tools.common.output import write_text_atomic
from vbus.input_file import read_regular_text

#: The largest results document read (bytes): a whole study's is under 2 MiB.
RESULTS_MAX_BYTES = 64 << 20

JsonValue = Any
"""Any JSON value (an object of user options, a configuration): written and read unchecked."""

R = TypeVar("R", bound="Record")


class RecordError(ValueError):
    """A results document that does not match its record types (the message names where)."""


class Absent(enum.Enum):
    """Type of :data:`ABSENT`: a field whose key is left out of the JSON object."""

    ABSENT = "absent"


ABSENT: Final = Absent.ABSENT
"""The value of a field that is not in the JSON object (``None`` is written as ``null``)."""


class _Mark(enum.Enum):
    """Type of :data:`INLINE` and :data:`EMPTY_WHEN_NONE`."""

    INLINE = "inline"
    EMPTY_WHEN_NONE = "empty_when_none"


INLINE: Final = _Mark.INLINE
"""``Annotated[R, INLINE]``: the fields of record R are written into this object, not under the
field's name (e.g. the metrics shared by several kinds of row)."""

EMPTY_WHEN_NONE: Final = _Mark.EMPTY_WHEN_NONE
"""``Annotated[T | None, EMPTY_WHEN_NONE]``: ``None`` is written as ``{}`` and ``{}`` read as
``None``."""


@dataclasses.dataclass(frozen=True, slots=True)
class JsonKey:
    """``Annotated[T, JsonKey("p99.9")]``: the JSON key of a field, when it is no Python name."""

    key: str


class FieldSpec(typing.NamedTuple):
    """One field of a record as its JSON form sees it (:func:`record_fields`)."""

    name: str  #: the attribute
    key: str  #: the JSON key
    type: Any  #: the value type (its ``Annotated`` marks taken off)
    inline: bool  #: :data:`INLINE`
    empty_when_none: bool  #: :data:`EMPTY_WHEN_NONE`


class Record:
    """Base of the result records (frozen dataclasses, each field with a ``#:`` doc comment)."""

    __slots__ = ()
    __dataclass_fields__: ClassVar[dict[str, dataclasses.Field[Any]]]

    def to_json(self) -> dict[str, Any]:
        """The JSON object: keys in field order, :data:`ABSENT` fields left out."""
        out: dict[str, Any] = {}
        for f in record_fields(type(self)):
            value = getattr(self, f.name)
            if value is ABSENT:
                continue
            if f.inline:
                out.update(value.to_json())
                continue
            if value is None and f.empty_when_none:
                out[f.key] = {}
                continue
            out[f.key] = _to_json(value)
        return out

    @classmethod
    def from_json(cls: type[R], data: object, where: str = "") -> R:
        """The record of JSON ``data`` (as :func:`json.loads` gives it), every value checked.

        Raises
        ------
        RecordError
            A missing or unknown key, or a value not of its field's type; the message starts
            with the path of the value (``where`` is the path of ``data`` itself).
        """
        value = _from_json(cls, data, where or cls.__name__)
        assert isinstance(value, cls)
        return value


def _to_json(value: Any) -> Any:
    if isinstance(value, Record):
        return value.to_json()
    if isinstance(value, (list, tuple)):
        return [_to_json(v) for v in value]
    if isinstance(value, dict):
        return {k: _to_json(v) for k, v in value.items()}
    return value


def record_fields(cls: type[Record]) -> tuple[FieldSpec, ...]:
    """The fields of ``cls`` in order, with their resolved types and JSON keys.

    Raises
    ------
    TypeError
        An ``Annotated`` mark this module does not know.
    """
    return _record_fields(cast("type", cls))


@cache
def _record_fields(cls: type) -> tuple[FieldSpec, ...]:
    hints = typing.get_type_hints(cls, include_extras=True)
    out = []
    for f in dataclasses.fields(cls):
        tp = hints[f.name]
        marks: tuple[object, ...] = ()
        if get_origin(tp) is Annotated:
            tp, *extras = get_args(tp)
            marks = tuple(extras)
        keys = [m.key for m in marks if isinstance(m, JsonKey)]
        if len(keys) > 1 or any(not isinstance(m, (JsonKey, _Mark)) for m in marks):
            raise TypeError(f"{cls.__name__}.{f.name}: unknown Annotated marks {marks!r}")
        key = keys[0] if keys else f.name
        out.append(FieldSpec(f.name, key, tp, INLINE in marks, EMPTY_WHEN_NONE in marks))
    return tuple(out)


def is_record(tp: Any) -> bool:
    return isinstance(tp, type) and issubclass(tp, Record)


def union_members(tp: Any) -> tuple[Any, ...]:
    """The alternatives of a union type (a 1-tuple for any other type)."""
    if get_origin(tp) in (Union, types.UnionType):
        return get_args(tp)
    return (tp,)


def _describe(value: object) -> str:
    text = repr(value)
    return text if len(text) <= 60 else text[:57] + "..."


def _fail(where: str, expected: str, value: object) -> RecordError:
    return RecordError(f"{where}: expected {expected}, got {_describe(value)}")


class Scalar(typing.NamedTuple):
    """How a scalar field type is written in JSON."""

    json_type: str  #: its JSON Schema type
    takes: Callable[[object], bool]  #: does a decoded JSON value fit it
    expected: str  #: what the error of a value that does not fit says was expected


#: The scalar field types. A JSON true/false is no number (bool is an int subclass in
#: Python); an integer is a number.
SCALARS: dict[type, Scalar] = {
    type(None): Scalar("null", lambda data: data is None, "null"),
    bool: Scalar("boolean", lambda data: isinstance(data, bool), "true or false"),
    int: Scalar(
        "integer", lambda data: isinstance(data, int) and not isinstance(data, bool), "an integer"
    ),
    float: Scalar(
        "number",
        lambda data: isinstance(data, (int, float)) and not isinstance(data, bool),
        "a number",
    ),
    str: Scalar("string", lambda data: isinstance(data, str), "a string"),
}


def _from_json(tp: Any, data: object, where: str) -> Any:
    """``data`` checked against ``tp`` (and turned into records where ``tp`` says so)."""
    if tp is Any:
        return data
    members = [m for m in union_members(tp) if m is not Absent]
    if len(members) > 1:
        errors: list[RecordError] = []
        for member in members:
            try:
                return _from_json(member, data, where)
            except RecordError as exc:
                errors.append(exc)
        # An object no record alternative takes: the complaint of the record whose keys it
        # matches best (fewest unknown keys) says why.
        records = [(m, e) for m, e in zip(members, errors, strict=True) if is_record(m)]
        if records and isinstance(data, dict):
            raise min(records, key=lambda me: len(set(data) - _keys(me[0])))[1]
        raise _fail(where, " or ".join(type_name(m) for m in members), data)
    tp = members[0]
    if tp is Any:
        return data
    origin = get_origin(tp)
    if is_record(tp):
        return _record_from_json(tp, data, where)
    if origin is Literal:
        if data not in get_args(tp) or isinstance(data, bool):
            raise _fail(where, "one of " + ", ".join(map(repr, get_args(tp))), data)
        return data
    if origin in (list, tuple):
        if not isinstance(data, list):
            raise _fail(where, "a list", data)
        item = get_args(tp)[0]
        values = [_from_json(item, v, f"{where}[{i}]") for i, v in enumerate(data)]
        return values if origin is list else tuple(values)
    if origin is dict:
        if not isinstance(data, dict):
            raise _fail(where, "an object", data)
        item = get_args(tp)[1]
        return {k: _from_json(item, v, f"{where}.{k}") for k, v in data.items()}
    scalar = SCALARS.get(tp)
    if scalar is not None:
        if not scalar.takes(data):
            raise _fail(where, scalar.expected, data)
        return data
    raise TypeError(f"{where}: field type {tp!r} is not supported by tools.common.records")


def _record_from_json(cls: type[Record], data: object, where: str) -> Record:
    if not isinstance(data, dict):
        raise _fail(where, f"an object ({cls.__name__})", data)
    known = _keys(cls)
    unknown = [k for k in data if k not in known]
    if unknown:
        raise RecordError(f"{where}: unknown key(s) {', '.join(map(repr, unknown))} "
                          f"({cls.__name__} has {', '.join(sorted(known))})")  # fmt: skip
    kwargs: dict[str, Any] = {}
    for f in record_fields(cls):
        name, tp = f.key, f.type
        path = f"{where}.{name}"
        if f.inline:
            inner = _keys(tp)
            kwargs[f.name] = _record_from_json(tp, {k: v for k, v in data.items() if k in inner},
                                               where)  # fmt: skip
            continue
        if name not in data:
            if Absent in union_members(tp):
                kwargs[f.name] = ABSENT
                continue
            raise RecordError(f"{path}: missing")
        value = data[name]
        if f.empty_when_none and value == {}:
            kwargs[f.name] = None
            continue
        kwargs[f.name] = _from_json(tp, value, path)
    try:
        return cls(**kwargs)
    except (TypeError, ValueError) as exc:
        raise RecordError(f"{where}: {exc}") from exc


def _keys(cls: type[Record]) -> set[str]:
    """The JSON keys of ``cls``: its fields', an inline record's in its place."""
    out: set[str] = set()
    for f in record_fields(cls):
        out |= _keys(f.type) if f.inline else {f.key}
    return out


def load(cls: type[R], path: str | Path) -> R:
    """The record of the JSON file ``path``.

    Raises
    ------
    RecordError
        The file cannot be read (or is not a regular file, is larger than
        :data:`RESULTS_MAX_BYTES` or is not UTF-8 text), is not JSON, or does not match ``cls``
        (the message names the file and the path of the first bad value).
    """
    try:
        text = read_regular_text(path, RESULTS_MAX_BYTES)
    except OSError as exc:  # (NotTextError too: not UTF-8)
        raise RecordError(f"{path}: cannot read it ({exc.strerror or exc})") from exc
    try:
        data = json.loads(text)
    # RecursionError: nested too deeply.
    except (ValueError, RecursionError) as exc:
        raise RecordError(f"{path}: not JSON ({exc})") from exc
    try:
        return cls.from_json(data)
    except RecordError as exc:
        raise RecordError(f"{path}: {exc} (not a results file of this version?)") from exc


def write_json(path: str | Path, record: Record) -> None:
    """Write ``record`` to ``path`` as the tools' results files are written (indent 1, ASCII,
    a final newline), atomically (:func:`tools.common.output.write_text_atomic`): a crash or a
    full disk while writing leaves the previous file whole."""
    write_text_atomic(path, json.dumps(record.to_json(), indent=1) + "\n")


def type_name(tp: Any) -> str:
    """A reader's name of a field type (Markdown reference and error messages)."""
    if tp is Any:
        return "any JSON value"
    members = union_members(tp)
    if len(members) > 1:
        alternatives = [type_name(m) for m in members if m is not Absent] or ["any JSON value"]
        missing = " (key may be missing)" if Absent in members else ""
        return " or ".join(alternatives) + missing
    origin = get_origin(tp)
    if is_record(tp):
        return f"`{tp.__name__}`"
    if origin is Literal:
        return " \\| ".join(f'`"{a}"`' for a in get_args(tp))
    if origin in (list, tuple):
        return f"list of {type_name(get_args(tp)[0])}"
    if origin is dict:
        return f"object of {type_name(get_args(tp)[1])}"
    return SCALARS[tp].json_type if tp in SCALARS else repr(tp)
