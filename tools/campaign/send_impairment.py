"""A real sender's timing on the bus target: loss, bursts, duplicates, latency and jitter.

:class:`SendImpairment` applies a :class:`vbus.timing.MessageProfile` to the frames a node
outputs, with :class:`vbus.impair.Impairment`, the simulated bus's own model, so that a case
means the same on the simulated and on a real bus; the jitter suite's injector
(:class:`tools.campaign.inject.FaultInjector`) sends through it on the bus target.
"""

from __future__ import annotations

import heapq
from collections.abc import Sequence

from dbc.codec import Codec
from dbc.frame import Frame
from vbus.impair import Impairment, message_rng
from vbus.timing import MessageProfile


class SendImpairment:
    """Loss, bursts, duplicates, latency and jitter of a real sender, per message.

    Parameters
    ----------
    profiles
        Message name -> its timing profile (messages not listed pass untouched).
    codec
        For the message names.
    seed
        Seed of the per-message random streams (:func:`vbus.impair.message_rng` naming).
    """

    def __init__(self, profiles: dict[str, MessageProfile], codec: Codec, seed: int) -> None:
        self._impair = {
            codec.frame_id(name): Impairment(p, message_rng(seed, name))
            for name, p in profiles.items()
            if p.impaired
        }
        self._queue: list[tuple[int, int, Frame]] = []
        self._seq = 0
        self._last_ready: dict[int, int] = {}
        self.dropped = 0
        self.duplicated = 0
        #: (output time, frame) of every frame lost, in order.
        self.lost: list[tuple[int, Frame]] = []

    def submit(self, frames: Sequence[Frame], now_ns: int) -> None:
        """Queue ``frames`` output at ``now_ns`` (lost ones never reach the queue)."""
        for frame in frames:
            impair = self._impair.get(frame.arbitration_id)
            ready, copies = now_ns, 1
            if impair is not None:
                if impair.lost():
                    self.dropped += 1
                    self.lost.append((now_ns, frame))
                    continue
                copies = impair.copies()
                self.duplicated += copies - 1
                ready += impair.delay_ns()
            # Frames of one id keep their order, as in a sender's transmit queue.
            ready = max(ready, self._last_ready.get(frame.arbitration_id, 0))
            self._last_ready[frame.arbitration_id] = ready
            for _ in range(copies):
                self._seq += 1
                heapq.heappush(self._queue, (ready, self._seq, frame))

    def release(self, now_ns: int) -> list[Frame]:
        """Frames whose delay has passed at ``now_ns``, in release order."""
        out: list[Frame] = []
        while self._queue and self._queue[0][0] <= now_ns:
            out.append(heapq.heappop(self._queue)[2])
        return out

    def next_release_ns(self) -> int | None:
        """When the next delayed frame is due, None if none is waiting."""
        return self._queue[0][0] if self._queue else None
