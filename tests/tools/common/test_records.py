"""Result records: their JSON is the file's, byte for byte, and a bad file is refused by path."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import jsonschema
import pytest

from tools.common.records import (
    ABSENT,
    EMPTY_WHEN_NONE,
    INLINE,
    Absent,
    JsonKey,
    JsonValue,
    Record,
    RecordError,
    load,
    write_json,
)
from tools.common.records_schema import field_docs, json_schema, reference_markdown, replace_block


@dataclass(frozen=True, slots=True)
class Inner(Record):
    """An inner record."""

    a_m: float  #: a length [m]
    b: int  #: a count


@dataclass(frozen=True, slots=True, kw_only=True)
class Outer(Record):
    """An outer record with every kind of field."""

    name: str  #: a name
    inner: Annotated[Inner, INLINE]  #: inline
    maybe: float | None  #: null or a number
    items: list[Inner]  #: a list of records
    by_name: dict[str, int]  #: counts by name
    counts: Annotated[Inner | None, EMPTY_WHEN_NONE]  #: {} when there is none
    extra: str | Absent = ABSENT  #: only sometimes
    dotted: Annotated[float | Absent, JsonKey("p99.9")] = ABSENT  #: a key that is no Python name
    # a plain comment above the doc comment is not part of it
    #: anything: the text of a doc comment above its field,
    #: its lines joined by a space
    free: JsonValue
    kind: Inner | Absent = ABSENT  #: a record or nothing


def _outer(**kw: object) -> Outer:
    base: dict[str, object] = {
        "name": "x", "inner": Inner(1.5, 2), "maybe": None, "items": [Inner(0, 1)],
        "by_name": {"b": 2, "a": 1}, "counts": None, "free": {"z": [1, "y"]},
    }  # fmt: skip
    return Outer(**{**base, **kw})  # type: ignore[arg-type]


def test_json_keeps_field_order_inlines_and_leaves_absent_keys_out() -> None:
    doc = _outer().to_json()
    assert list(doc) == ["name", "a_m", "b", "maybe", "items", "by_name", "counts", "free"]
    assert doc["counts"] == {} and doc["maybe"] is None and doc["items"] == [{"a_m": 0, "b": 1}]
    assert list(doc["by_name"]) == ["b", "a"]  # a dict keeps its own order
    full = _outer(extra="e", dotted=1.0, kind=Inner(3.0, 4)).to_json()
    assert list(full)[-4:] == ["extra", "p99.9", "free", "kind"]


@pytest.mark.parametrize(
    "record",
    [_outer(), _outer(extra="e", dotted=math.inf, counts=Inner(2, 3), maybe=0.1, kind=Inner(1, 1))],
)
def test_a_record_reads_back_to_itself_and_to_the_same_text(record: Outer) -> None:
    text = json.dumps(record.to_json(), indent=1)
    again = Outer.from_json(json.loads(text))
    assert again == record
    assert json.dumps(again.to_json(), indent=1) == text
    assert isinstance(again.items[0].a_m, int)  # an int stays an int: the same text


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"a_m": "x"}, "Outer.a_m: expected a number, got 'x'"),
        ({"b": 1.5}, "Outer.b: expected an integer, got 1.5"),
        ({"b": True}, "Outer.b: expected an integer, got True"),
        ({"items": [{"a_m": 1}]}, "Outer.items[0].b: missing"),
        ({"items": [{"a_m": 1, "b": 2, "c": 3}]}, "Outer.items[0]: unknown key(s) 'c'"),
        ({"by_name": {"a": "1"}}, "Outer.by_name.a: expected an integer, got '1'"),
        ({"counts": {"a_m": 1}}, "Outer.counts.b: missing"),
        ({"maybe": "no"}, "Outer.maybe: expected number or null, got 'no'"),
        ({"kind": {"a_m": None, "b": 1}}, "Outer.kind.a_m: expected a number, got None"),
        ({"surprise": 1}, "Outer: unknown key(s) 'surprise'"),
    ],
)
def test_a_malformed_document_is_refused_with_the_path_of_the_bad_value(
    change: dict[str, object], message: str
) -> None:
    doc = {**_outer().to_json(), **change}
    with pytest.raises(RecordError) as info:
        Outer.from_json(doc)
    assert str(info.value).startswith(message)


def test_load_names_the_file_and_refuses_what_is_not_json(tmp_path: Path) -> None:
    good = tmp_path / "good.json"
    write_json(good, _outer())
    assert load(Outer, good) == _outer()
    assert good.read_text(encoding="utf-8").endswith("}\n")
    bad = tmp_path / "bad.json"
    bad.write_text("{", encoding="utf-8")
    with pytest.raises(RecordError, match=r"bad.json: not JSON"):
        load(Outer, bad)
    bad.write_text("[" * 100_000 + "]" * 100_000, encoding="utf-8")  # (a RecursionError)
    with pytest.raises(RecordError, match=r"bad.json: not JSON"):
        load(Outer, bad)
    bad.write_text(json.dumps({**_outer().to_json(), "b": "2"}), encoding="utf-8")
    with pytest.raises(RecordError, match=r"bad.json: Outer.b: expected an integer"):
        load(Outer, bad)
    with pytest.raises(RecordError, match=r"missing.json: cannot read it"):
        load(Outer, tmp_path / "missing.json")
    with bad.open("wb") as handle:
        handle.truncate(200 << 20)  # sparse: nothing on disk, 200 MB once read
    with pytest.raises(RecordError, match=r"bad.json: cannot read it \(larger than 64 MiB\)"):
        load(Outer, bad)


def test_the_schema_accepts_what_the_record_writes_and_rejects_what_it_refuses() -> None:
    schema = json_schema(Outer, "outer")
    jsonschema.Draft202012Validator.check_schema(schema)
    validator = jsonschema.Draft202012Validator(schema)
    for record in (_outer(), _outer(extra="e", dotted=2.0, counts=Inner(1, 2), kind=Inner(1, 1))):
        validator.validate(record.to_json())
    assert set(schema["$defs"]) == {"Outer", "Inner"}
    props = schema["$defs"]["Outer"]["properties"]
    assert "a_m" in props and "inner" not in props  # inline
    assert props["a_m"]["description"] == "a length [m]"
    required = schema["$defs"]["Outer"]["required"]
    assert "extra" not in required and "p99.9" not in required and "maybe" in required
    for change in ({"b": "1"}, {"surprise": 1}, {"counts": {"a_m": 1}}, {"items": [{}]}):
        with pytest.raises(jsonschema.ValidationError):
            validator.validate({**_outer().to_json(), **change})
    doc = _outer().to_json()
    del doc["name"]
    with pytest.raises(jsonschema.ValidationError):
        validator.validate(doc)


def test_the_reference_tables_list_every_field_with_its_meaning() -> None:
    text = reference_markdown(Outer)
    assert "#### `Outer`" in text and "#### `Inner`" in text
    assert "| `inner` | the fields of `Inner`, inline | inline |" in text
    assert "| `counts` | `Inner` or `{}` | {} when there is none |" in text
    assert "| `extra` | string (key may be missing) | only sometimes |" in text
    assert "| `p99.9` |" in text


def test_replace_block_needs_its_markers() -> None:
    text = "a\n<!-- begin x -->\nold\n<!-- end x -->\nb\n"
    assert replace_block(text, "x", "new") == "a\n<!-- begin x -->\n\nnew\n\n<!-- end x -->\nb\n"
    with pytest.raises(ValueError, match="no <!-- begin y -->"):
        replace_block(text, "y", "new")


def test_a_field_is_documented_by_its_doc_comment_on_its_line_or_above_it() -> None:
    docs = field_docs(Outer)
    assert docs["name"] == "a name" and docs["dotted"] == "a key that is no Python name"
    assert (
        docs["free"]
        == "anything: the text of a doc comment above its field, its lines joined by a space"
    )
    assert (
        json_schema(Outer, "outer")["$defs"]["Outer"]["properties"]["free"]["description"]
        == docs["free"]
    )


@dataclass(frozen=True, slots=True)
class Undocumented(Record):
    """A field without a doc comment."""

    a: int  # a plain comment is no doc comment


@dataclass(frozen=True, slots=True)
class TwiceDocumented(Record):
    """A field with a doc comment above it and one on its line."""

    #: above
    a: int  #: and on its line


@dataclass(frozen=True, slots=True)
class UnknownMark(Record):
    """A field with an ``Annotated`` mark the records do not know."""

    a: Annotated[int, "inline"]  #: a string is no mark


@pytest.mark.parametrize(
    ("record", "message"),
    [
        (Undocumented, "Undocumented.a: no #: doc comment"),
        (TwiceDocumented, "TwiceDocumented.a: two doc comments"),
        (UnknownMark, "UnknownMark.a: unknown Annotated marks"),
    ],
)
def test_a_record_needs_one_doc_comment_per_field_and_known_marks(
    record: type[Record], message: str
) -> None:
    with pytest.raises(TypeError, match=message):
        json_schema(record, "x")
