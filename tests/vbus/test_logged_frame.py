"""`vbus.result.LoggedFrame` is a value: equal, hashed and pickled by its fields, unpacked as
the tuple it was, and read-only to mypy (compiled, an assignment raises)."""

from __future__ import annotations

import pickle

from dbc import Frame
from vbus.result import LoggedFrame

FRAME = Frame(0x100, b"\x01\x02")


def test_a_logged_frame_is_a_value_of_its_fields() -> None:
    entry = LoggedFrame(1_000_000, "ecu", FRAME, 900_000)
    same = LoggedFrame(1_000_000, "ecu", Frame(0x100, b"\x01\x02"), 900_000)
    assert entry == same and hash(entry) == hash(same)
    for other in (
        LoggedFrame(1_000_001, "ecu", FRAME, 900_000),
        LoggedFrame(1_000_000, "plant", FRAME, 900_000),
        LoggedFrame(1_000_000, "ecu", Frame(0x100, b"\x01\x03"), 900_000),
        LoggedFrame(1_000_000, "ecu", FRAME, 900_001),
    ):
        assert entry != other
    assert entry != (1_000_000, "ecu", FRAME, 900_000)  # not a tuple any more
    assert pickle.loads(pickle.dumps(entry)) == entry
    assert len({entry, same}) == 1


def test_a_logged_frame_unpacks_and_prints_as_its_fields() -> None:
    entry = LoggedFrame(5, "plant", FRAME, 3)
    time_ns, sender, frame, start_ns = entry
    assert (time_ns, sender, frame, start_ns) == (5, "plant", FRAME, 3)
    assert (entry[0], entry[1], entry[2], entry[3], entry[-1]) == (5, "plant", FRAME, 3, 3)
    assert len(entry) == 4 and tuple(entry) == (5, "plant", FRAME, 3)
    text = repr(LoggedFrame(5, "plant", FRAME, 3))
    assert text.startswith("LoggedFrame(time_ns=5, sender='plant', frame=Frame(")
    assert text.endswith("start_ns=3)")
