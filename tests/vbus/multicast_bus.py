"""An in-memory bus that behaves like udp_multicast for the echo filter's tests."""

from __future__ import annotations

import queue

import can


class MulticastLike(can.BusABC):
    """Like udp_multicast: every member of ``members``, the sender included, gets each frame
    it sends (alone, a bus receives its own frames back). ``channel`` kept."""

    def __init__(self, members: list[queue.Queue[can.Message]] | None = None) -> None:
        self._queue: queue.Queue[can.Message] = queue.Queue()
        self._members = [] if members is None else members
        self._members.append(self._queue)
        super().__init__(channel="mc")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        for member in self._members:
            member.put(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            return self._queue.get(timeout=timeout), False
        except queue.Empty:
            return None, False
