"""Loading ``brake.dbc``, the wire contract, as package data."""

from __future__ import annotations

import functools
from importlib import resources

import cantools.database
from cantools.database.can import Database

from dbc.errors import DatabaseError

__all__ = ["DBC_RESOURCE", "load_database", "signal_range", "signal_scale"]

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
    text = resources.files("dbc").joinpath(DBC_RESOURCE).read_text(encoding="utf-8")
    # strict=True: overlapping signals or signals outside the frame are load errors.
    database = cantools.database.load_string(text, database_format="dbc", strict=True)
    if not isinstance(database, Database):
        raise DatabaseError(f"{DBC_RESOURCE} is not a CAN database")
    return database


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
