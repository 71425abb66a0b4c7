"""Loading ``brake.dbc``, the wire contract, as package data."""

from __future__ import annotations

import functools
import hashlib
import weakref
from importlib import resources

import cantools.database
from cantools.database.can import Database

from dbc.errors import DatabaseError

__all__ = ["DBC_RESOURCE", "load_database", "signal_range", "signal_scale", "source_sha256"]

#: File name of the DBC inside the ``dbc`` package.
DBC_RESOURCE = "brake.dbc"


@functools.cache
def load_database() -> Database:
    """Return the cantools database of ``dbc/brake.dbc``, loaded strictly, once per process.

    The file is read through :mod:`importlib.resources`, so it is found in an installed wheel
    as well as in a source checkout.

    Returns
    -------
    cantools.database.can.Database
        Shared instance: treat it as read-only.

    Raises
    ------
    DatabaseError
        If the file is not a CAN database.
    """
    raw = resources.files("dbc").joinpath(DBC_RESOURCE).read_bytes()
    # As read_text() would give it: UTF-8, universal newlines.
    text = raw.decode("utf-8").replace("\r\n", "\n").replace("\r", "\n")
    # strict=True: overlapping signals or signals outside the frame are load errors.
    database = cantools.database.load_string(text, database_format="dbc", strict=True)
    if not isinstance(database, Database):
        raise DatabaseError(f"{DBC_RESOURCE} is not a CAN database")
    _SOURCE_SHA256[database] = hashlib.sha256(raw).hexdigest()
    return database


# The SHA-256 of the file each database of load_database() was read from.
_SOURCE_SHA256: weakref.WeakKeyDictionary[Database, str] = weakref.WeakKeyDictionary()


def source_sha256(database: Database) -> str | None:
    """The SHA-256 of the file :func:`load_database` read `database` from, None for any other
    database (one a caller loaded itself, or a copy): what tells the codec that a database is
    the one the build compiled the generated functions of (:func:`dbc.specialise.built_factories`).
    """
    return _SOURCE_SHA256.get(database)


def signal_range(database: Database, message: str, signal: str) -> tuple[float, float]:
    """The DBC range ``[minimum, maximum]`` of ``message.signal`` (infinite where none is given).

    What a sender saturates a physical value to before encoding it.
    """
    sig = database.get_message_by_name(message).get_signal_by_name(signal)
    low = -float("inf") if sig.minimum is None else float(sig.minimum)
    high = float("inf") if sig.maximum is None else float(sig.maximum)
    return low, high


def signal_scale(database: Database, message: str, signal: str) -> float:
    """The DBC scale (resolution, one raw step) of ``message.signal``."""
    return float(database.get_message_by_name(message).get_signal_by_name(signal).scale)
