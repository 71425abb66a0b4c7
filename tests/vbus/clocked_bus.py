"""A python-can bus on a :class:`vbus.clock.FakeClock`, for the wall-clock runner tests.

A subclass says what ``recv(timeout)`` returns and how far it moves the clock (instead of
waiting); :class:`ClockedBus` records what the runner sends, stamped on that clock.
"""

from __future__ import annotations

import can

from vbus.clock import FakeClock

#: realtime - monotonic of the runner tests' fake clocks (a realtime stamp is OFFSET_NS + ns).
OFFSET_NS = 1_700_000_000 * 1_000_000_000


class ClockedBus(can.BusABC):
    """The common part of the runner tests' fake buses: the clock, and ``sent`` (clock ns,
    message) in send order. Subclasses override ``recv``."""

    def __init__(self, clock: FakeClock, channel: str) -> None:
        self._clock = clock
        self.sent: list[tuple[int, can.Message]] = []
        super().__init__(channel=channel)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append((self._clock.now_ns(), msg))

    def _wait_end_ns(self, timeout: float | None) -> int:
        """Clock ns at which a ``recv(timeout)`` from now times out."""
        assert timeout is not None, "the runner always waits with a timeout"
        return self._clock.now_ns() + round(timeout * 1e9)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        raise AssertionError("recv is overridden")
