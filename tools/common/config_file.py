"""Reading a user's configuration file (``.json`` or ``.toml``) into a table, or one clear error."""

from __future__ import annotations

import importlib
import json
import sys
from pathlib import Path
from typing import Any

from vbus.input_file import read_regular_text

#: The largest configuration file read (bytes): a config or criteria file is a few hundred
#: bytes; one larger than this is refused unread, not parsed in memory.
CONFIG_MAX_BYTES = 4 << 20


def read_table(path: str | Path, what: str, error: type[ValueError]) -> dict[str, Any]:
    """The top-level table of the ``.json`` or ``.toml`` file ``path``.

    Parameters
    ----------
    path
        The file; its suffix says the format (any case).
    what
        What the file holds, for the messages ("a config", "criteria").
    error
        The exception raised, with a one-line ``"<path>: ..."`` message.

    Raises
    ------
    error
        The file cannot be read (or is not a regular file: a FIFO would block; or is larger
        than :data:`CONFIG_MAX_BYTES`), is not UTF-8, has another suffix, does not parse (TOML
        needs Python 3.11; a key given twice in one table does not parse, in JSON as in TOML),
        or its top level is not a table.
    """
    p = Path(path)
    suffix = p.suffix.lower()
    if suffix not in (".json", ".toml"):
        raise error(f"{p}: {what} must be a .json or .toml file")
    try:
        text = read_regular_text(p, CONFIG_MAX_BYTES)
    except OSError as exc:  # (NotTextError too: not UTF-8)
        raise error(f"{p}: cannot read: {exc.strerror}") from None
    text = text.replace("\r\n", "\n").replace("\r", "\n")
    if suffix == ".toml" and sys.version_info < (3, 11):  # pragma: no cover
        raise error(f"{p}: TOML needs Python 3.11; use a .json file")
    try:
        # tomllib imported by name: mypy checks for Python 3.10, which has no tomllib.
        data = (
            json.loads(text, object_pairs_hook=_each_key_once)
            if suffix == ".json"
            else importlib.import_module("tomllib").loads(text)
        )
    # json.JSONDecodeError and tomllib.TOMLDecodeError; RecursionError: nested too deeply for
    # either parser (a few thousand brackets), as malformed as any other syntax error.
    except (ValueError, RecursionError) as exc:
        raise error(f"{p}: invalid {p.suffix[1:]}: {exc}") from None
    if not isinstance(data, dict):
        raise error(f"{p}: the top level must be a table/object")
    return data


def _each_key_once(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    """A JSON object from its ``pairs``, refusing a key given twice (json's own default keeps
    the last silently; TOML refuses it): ``ValueError``, reported as the file not parsing."""
    table: dict[str, Any] = {}
    for key, value in pairs:
        if key in table:
            raise ValueError(f"key {key!r} given twice in one object")
        table[key] = value
    return table
