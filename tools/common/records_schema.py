"""What the result records mean: JSON Schemas and the field tables of ``docs/RESULTS.md``.

:func:`json_schema` (JSON Schema 2020-12) and :func:`reference_markdown` describe a record
type of :mod:`tools.common.records` and every record inside it, from the field types and their
``#:`` doc comments (:func:`field_docs`); :func:`replace_block` puts generated text between the
markers of a Markdown file (``make schema``).
"""

from __future__ import annotations

import ast
import dataclasses
import inspect
import io
import json
import re
import textwrap
import tokenize
from collections.abc import Iterator
from functools import cache
from typing import Any, Literal, cast, get_args, get_origin

from tools.common.records import (
    SCALARS,
    Absent,
    Record,
    is_record,
    record_fields,
    type_name,
    union_members,
)

SCHEMA_DIALECT = "https://json-schema.org/draft/2020-12/schema"


def field_docs(cls: type[Record]) -> dict[str, str]:
    """The meaning (and unit) of each field of ``cls``: its ``#:`` doc comment, the comment's
    lines joined by a space.

    A field's doc comment stands after the field on its (last) line, or on the lines just above
    it (the convention Sphinx's autodoc reads).

    Raises
    ------
    TypeError
        A field without a doc comment, or with both kinds.
    """
    return _field_docs(cast("type", cls))


@cache
def _field_docs(cls: type) -> dict[str, str]:
    source = textwrap.dedent("".join(inspect.getsourcelines(cls)[0]))
    comments: dict[int, tuple[bool, str]] = {}  # line -> (alone on its line, text)
    code_lines: set[int] = set()
    for tok in tokenize.generate_tokens(io.StringIO(source).readline):
        if tok.type == tokenize.COMMENT and tok.string.startswith("#:"):
            comments[tok.start[0]] = (tok.start[0] not in code_lines, tok.string[2:].strip())
        elif tok.type not in _NOT_CODE:
            code_lines.add(tok.start[0])
    body = cast("ast.ClassDef", ast.parse(source).body[0]).body
    spans = {st.target.id: (st.lineno, st.end_lineno or st.lineno) for st in body
             if isinstance(st, ast.AnnAssign) and isinstance(st.target, ast.Name)}  # fmt: skip
    out = {}
    for f in dataclasses.fields(cls):
        first, last = spans[f.name]
        above: list[str] = []
        line = first - 1
        while line in comments and comments[line][0]:
            above.insert(0, comments[line][1])
            line -= 1
        after = comments.get(last)
        trailing = [after[1]] if after is not None and not after[0] else []
        if bool(above) == bool(trailing):
            kind = "two doc comments" if above else "no #: doc comment"
            raise TypeError(f"{cls.__name__}.{f.name}: {kind} (one, on its line or above it)")
        out[f.name] = " ".join(above or trailing)
    return out


#: Tokens that are no code (a ``#:`` comment after code documents that line's field).
_NOT_CODE = {tokenize.COMMENT, tokenize.NL, tokenize.NEWLINE, tokenize.INDENT, tokenize.DEDENT,
             tokenize.ENDMARKER}  # fmt: skip


def _schema_of(tp: Any, defs: dict[str, Any]) -> dict[str, Any]:
    if tp is Any:
        return {}
    members = [m for m in union_members(tp) if m is not Absent]
    if len(members) > 1:
        return {"anyOf": [_schema_of(m, defs) for m in members]}
    tp = members[0]
    if tp is Any:
        return {}
    origin = get_origin(tp)
    if is_record(tp):
        _define(tp, defs)
        return {"$ref": f"#/$defs/{tp.__name__}"}
    if origin is Literal:
        return {"enum": list(get_args(tp))}
    if origin in (list, tuple):
        return {"type": "array", "items": _schema_of(get_args(tp)[0], defs)}
    if origin is dict:
        return {"type": "object", "additionalProperties": _schema_of(get_args(tp)[1], defs)}
    return {"type": SCALARS[tp].json_type}


def _summary(cls: type) -> str:
    """The first paragraph of the class docstring, its reST markup as Markdown code."""
    text = " ".join((cls.__doc__ or cls.__name__).strip().split("\n\n")[0].split())
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def _define(cls: type[Record], defs: dict[str, Any]) -> None:
    if cls.__name__ in defs:
        return
    defs[cls.__name__] = {}  # placeholder: a record may contain itself
    props: dict[str, Any] = {}
    required = []
    for f in record_fields(cls):
        tp = f.type
        if f.inline:
            _define(tp, defs)
            props.update(defs[tp.__name__]["properties"])
            required += defs[tp.__name__]["required"]
            continue
        prop = _schema_of(tp, defs)
        if f.empty_when_none:
            prop = {"anyOf": [s for s in prop.get("anyOf", [prop]) if s != {"type": "null"}]
                    + [{"type": "object", "maxProperties": 0}]}  # fmt: skip
        props[f.key] = {"description": field_docs(cls)[f.name], **prop}
        if Absent not in union_members(tp):
            required.append(f.key)
    defs[cls.__name__] = {
        "type": "object",
        "description": _summary(cls),
        "properties": props,
        "required": required,
        "additionalProperties": False,
    }


def json_schema(cls: type[Record], title: str) -> dict[str, Any]:
    """The JSON Schema (2020-12) of a document of record type ``cls``.

    Numbers that are not finite (``Infinity``, ``NaN``: Python's :mod:`json` writes them, e.g. a
    distance ratio of a run that did not stop) are numbers to a validator of the parsed file.
    """
    defs: dict[str, Any] = {}
    _define(cls, defs)
    return {
        "$schema": SCHEMA_DIALECT,
        "title": title,
        "description": _summary(cls),
        "$ref": f"#/$defs/{cls.__name__}",
        "$defs": defs,
    }


def schema_text(cls: type[Record], title: str) -> str:
    """:func:`json_schema` as the committed file's text."""
    return json.dumps(json_schema(cls, title), indent=1, ensure_ascii=False) + "\n"


def _reachable(cls: type[Record], seen: dict[str, type[Record]]) -> None:
    if cls.__name__ in seen:
        return
    seen[cls.__name__] = cls
    for f in record_fields(cls):
        for inner in _inner_types(f.type):
            if is_record(inner):
                _reachable(inner, seen)


def _inner_types(tp: Any) -> Iterator[Any]:
    for member in union_members(tp):
        args = get_args(member)
        if get_origin(member) in (list, tuple, dict) and args:
            yield from _inner_types(args[-1] if get_origin(member) is dict else args[0])
        else:
            yield member


def reference_markdown(cls: type[Record]) -> str:
    """The field tables of ``cls`` and every record inside it (for ``docs/RESULTS.md``)."""
    seen: dict[str, type[Record]] = {}
    _reachable(cls, seen)
    lines: list[str] = []
    for name, rec in seen.items():
        lines += [f"#### `{name}`", "", _summary(rec), "", "| field | type | meaning |",
                  "|---|---|---|"]  # fmt: skip
        for f in record_fields(rec):
            meaning = " ".join(field_docs(rec)[f.name].split()).replace("|", "\\|")
            kind = type_name(f.type)
            if f.inline:
                kind = f"the fields of {kind}, inline"
            if f.empty_when_none:
                kind = kind.replace("null", "`{}`")
            lines.append(f"| `{f.key}` | {kind} | {meaning} |")
        lines.append("")
    return "\n".join(lines)


def replace_block(text: str, name: str, body: str) -> str:
    """``text`` with the lines between ``<!-- begin NAME -->`` and ``<!-- end NAME -->``
    replaced by ``body`` (the generated parts of ``docs/RESULTS.md``).

    Raises
    ------
    ValueError
        The markers are missing.
    """
    begin, end = f"<!-- begin {name} -->", f"<!-- end {name} -->"
    head, sep, rest = text.partition(begin)
    _, sep2, tail = rest.partition(end)
    if not sep or not sep2:
        raise ValueError(f"no {begin} ... {end} block")
    return f"{head}{begin}\n\n{body.strip()}\n\n{end}{tail}"
