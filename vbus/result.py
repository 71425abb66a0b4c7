"""What a simulated run returns: the frame log and per-message counters."""

from __future__ import annotations

from collections.abc import Iterator
from dataclasses import dataclass
from typing import Final, Literal

from dbc import Frame

__all__ = ["LoggedFrame", "MessageCounters", "SimResult", "StopReason"]

StopReason = Literal["stop", "until", "idle"]


class LoggedFrame:
    """One frame on the simulated bus (or one lost before reaching it).

    A value, as :class:`dbc.Frame` is (``Final`` attributes, compared and hashed by its
    fields), and a plain class for the same reason: the compiled event loop builds one per
    transmission with one native call (as a ``NamedTuple`` its constructor was a Python
    function). It unpacks and indexes as the tuple it was: ``time_ns, sender, frame, start_ns =
    entry``, ``entry[0]``.

    Attributes
    ----------
    time_ns : int
        End of transmission, when every other node received it (for a lost frame: when its
        sender output it).
    sender : str
        Name of the node that sent it.
    frame : Frame
        The bytes on the wire.
    start_ns : int
        Start of transmission (SOF); equals ``time_ns`` for a lost frame.
    """

    __slots__ = ("frame", "sender", "start_ns", "time_ns")

    def __init__(self, time_ns: int, sender: str, frame: Frame, start_ns: int) -> None:
        self.time_ns: Final = time_ns
        self.sender: Final = sender
        self.frame: Final = frame
        self.start_ns: Final = start_ns

    def _fields(self) -> tuple[int, str, Frame, int]:
        return (self.time_ns, self.sender, self.frame, self.start_ns)

    def __iter__(self) -> Iterator[int | str | Frame]:
        return iter(self._fields())

    def __len__(self) -> int:
        return 4

    def __getitem__(self, index: int) -> int | str | Frame:
        return self._fields()[index]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, LoggedFrame):
            return NotImplemented
        return self._fields() == other._fields()

    def __hash__(self) -> int:
        return hash(self._fields())

    def __repr__(self) -> str:
        time_ns, sender, frame, start_ns = self._fields()
        return f"LoggedFrame({time_ns=}, {sender=}, {frame=}, {start_ns=})"

    def __reduce__(self) -> tuple[type[LoggedFrame], tuple[int, str, Frame, int]]:
        return (type(self), self._fields())


@dataclass(frozen=True, slots=True)
class MessageCounters:
    """Counts for one message over a run.

    Attributes
    ----------
    queued : int
        Frames its senders output.
    sent : int
        Transmissions completed on the bus (duplicates included).
    delivered : int
        Receptions, summed over receiving nodes.
    dropped : int
        Frames lost (independently or in a burst) before reaching the bus.
    duplicated : int
        Extra copies put on the bus.
    """

    queued: int = 0
    sent: int = 0
    delivered: int = 0
    dropped: int = 0
    duplicated: int = 0

    @property
    def in_flight(self) -> int:
        """Frames still delayed, waiting or in transmission when the run ended."""
        return self.queued - self.dropped + self.duplicated - self.sent


@dataclass(frozen=True, slots=True)
class SimResult:
    """The outcome of `vbus.sim.Simulation.run`.

    Attributes
    ----------
    log : list of LoggedFrame
        Every completed transmission, in bus order.
    lost : list of LoggedFrame
        Every frame lost before the bus, in the order they were output.
    counters : dict
        `MessageCounters` per message name (``0x123`` for ids the DBC does not know).
    end_ns : int
        Simulated time at which the run ended.
    busy_ns : int
        Total time the bus carried completed frames (intermission included).
    events : int
        Scheduler events processed (a measure of the work done).
    stopped : {'stop', 'until', 'idle'}
        The stop predicate fired, the time limit was reached, or nothing was left to do.
    """

    log: list[LoggedFrame]
    lost: list[LoggedFrame]
    counters: dict[str, MessageCounters]
    end_ns: int
    busy_ns: int
    events: int
    stopped: StopReason

    @property
    def utilisation(self) -> float:
        """Fraction of the run the bus was busy (0 for an empty run)."""
        return self.busy_ns / self.end_ns if self.end_ns > 0 else 0.0
