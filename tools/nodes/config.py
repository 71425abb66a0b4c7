"""What both node command lines share: their configuration error and the DBC they load."""

from __future__ import annotations

import cantools
from cantools.database import Database

from dbc.codec import Codec


class ConfigError(ValueError):
    """A flag value that cannot work (one line for the user)."""


def load_codec(path: str | None) -> Codec:
    """The codec of ``path`` (a DBC file) or of the shipped ``brake.dbc``."""
    if path is None:
        return Codec()
    try:
        database = cantools.database.load_file(path, database_format="dbc", strict=True)
    except Exception as exc:  # cantools raises OSError, ParseError, UnicodeError, ...
        reason = " ".join(str(exc).split()) or type(exc).__name__
        raise ConfigError(f"cannot read DBC {path!r}: {reason}") from exc
    if not isinstance(database, Database):
        raise ConfigError(f"{path!r} is not a CAN database")
    return Codec(database)
