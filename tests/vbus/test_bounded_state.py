"""What the wall-clock runner keeps per frame or per tick is bounded, however long the run and
whatever the bus delivers: a count past the bound, never growth (and never a silent loss).

Bounds asserted on the retained structures themselves (their length), not on memory figures.
"""

from __future__ import annotations

import io
import queue
from pathlib import Path

import can

from tests.vbus.clocked_bus import OFFSET_NS, ClockedBus
from tests.vbus.multicast_bus import MulticastLike
from tests.vbus.wall_dummy_node import PingNode
from vbus.busconfig import ECHO_OUTSTANDING_MAX, EchoFilterBus
from vbus.clock import FakeClock
from vbus.log import REORDER_MAX_PENDING, TimeOrderedLog
from vbus.wall import LATENESS_BIN_NS, LATENESS_BINS, WallRunner, WallStats

MS = 1_000_000

#: Events of each flood: far more than any bound below.
FLOOD = 100_000


def test_lateness_bins_are_bounded_over_any_spread_of_lateness() -> None:
    # A loaded host over hours: ticks late by every amount from 0 to 1 s, which one bin per
    # distinct 10 µs of lateness would hold as 100 000 entries.
    stats = WallStats(late_threshold_ns=2_000_000)
    for k in range(FLOOD):
        stats.record_tick(k * LATENESS_BIN_NS)
    assert len(stats.lateness_bins) <= LATENESS_BINS + 1
    assert sum(stats.lateness_bins.values()) == stats.ticks == FLOOD  # every tick counted
    assert stats.ticks_beyond_bins == FLOOD - LATENESS_BINS
    # Below the bins' span the percentiles are exact to a bin; beyond it, the largest lateness.
    assert stats.lateness_percentile_ns(5) == FLOOD * 5 // 100 * LATENESS_BIN_NS
    assert stats.lateness_percentile_ns(99) == stats.max_lateness_ns == (FLOOD - 1) * 10_000
    assert f"{FLOOD - LATENESS_BINS} ticks beyond" in stats.summary()


def test_echoes_that_never_come_back_are_forgotten_and_counted() -> None:
    class NoEcho(can.BusABC):
        def __init__(self) -> None:
            super().__init__(channel="lossy")

        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            pass

        def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
            return None, False

    bus = EchoFilterBus(NoEcho())
    try:
        for k in range(FLOOD):
            bus.send(can.Message(arbitration_id=k % 2048, data=k.to_bytes(4, "little")))
    finally:
        bus.shutdown()
    assert bus.outstanding_echoes == ECHO_OUTSTANDING_MAX
    assert bus.echoes_forgotten == FLOOD - ECHO_OUTSTANDING_MAX
    assert bus.own_echoes_dropped + bus.outstanding_echoes + bus.echoes_forgotten == FLOOD


def test_a_flood_of_forged_and_duplicated_echoes_keeps_nothing() -> None:
    # A stranger replays copies of our frames with our marker, many times each: at most one
    # copy per send is taken for the echo, the rest are delivered as forged; nothing is kept.
    members: list[queue.Queue[can.Message]] = []
    mine = EchoFilterBus(MulticastLike(members))
    stranger = MulticastLike(members)
    sends = 1_000
    copies = FLOOD // sends
    try:
        for k in range(sends):
            frame = can.Message(arbitration_id=0x100, data=k.to_bytes(2, "little"))
            mine.send(frame)
            for _ in range(copies):
                stranger.send(
                    can.Message(arbitration_id=0x100, data=frame.data, channel=mine.marker)
                )
            while not members[0].empty():  # (an echo read makes recv(0) return None)
                mine.recv(timeout=0)
    finally:
        mine.shutdown()
        stranger.shutdown()
    assert mine.outstanding_echoes == 0
    assert mine.own_echoes_dropped == sends
    assert mine.forged_echoes == sends * copies
    assert mine.echoes_forgotten == 0


class _Lines(can.Listener):
    """A writer that keeps only how many records it was given."""

    def __init__(self) -> None:
        self.written = 0
        self.file = io.StringIO()

    def on_message_received(self, msg: can.Message) -> None:
        self.written += 1

    def stop(self) -> None:
        pass


def test_the_ordered_log_holds_a_bounded_number_of_records() -> None:
    # Frames stamped ahead of the flush clock (a peer's own timebase, passed on by its
    # interface) wait for their time to come: a flood of them must not all be held.
    lines = _Lines()
    log = TimeOrderedLog(lines, horizon_s=0.075)
    now_s = 1_000.0
    for k in range(FLOOD):
        log(can.Message(timestamp=now_s + 4.0, arbitration_id=k % 2048, is_rx=True))
        if k % 100 == 0:
            log.flush(now_s)
    assert log.pending <= REORDER_MAX_PENDING
    assert log.written_early == FLOOD - REORDER_MAX_PENDING
    assert lines.written == log.written_early  # none lost: the early ones are in the file
    log.stop()
    assert lines.written == FLOOD


class _AheadFlood(ClockedBus):
    """A peer flooding frames, one every 10 µs, all stamped with one instant ``AHEAD_NS`` after
    the flood began (its own frozen timebase, passed on; within the runner's re-anchoring
    distance)."""

    AHEAD_NS = 4_000_000_000

    def __init__(self, clock: FakeClock, frames: int) -> None:
        super().__init__(clock, "ahead")
        self.left = frames

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if not self.left:
            self._clock.set(self._wait_end_ns(timeout))
            return None
        self.left -= 1
        self._clock.advance(10_000)
        stamp_s = (OFFSET_NS + self.AHEAD_NS) / 1e9
        return can.Message(timestamp=stamp_s, arbitration_id=self.left % 2048, data=b"\x01")


def test_the_runner_counts_log_records_written_early(tmp_path: Path) -> None:
    frames = REORDER_MAX_PENDING + 1_000
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    bus = _AheadFlood(clock, frames)
    log_path = tmp_path / "ahead.log"
    node = PingNode(period_ns=10 * MS)
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=frames * 10_000 + 20 * MS)
    stats = runner.run()
    bus.shutdown()
    assert stats.frames_rx == frames
    assert stats.log_written_early >= frames - REORDER_MAX_PENDING
    assert "log records written early" in stats.summary()
    with can.LogReader(log_path) as reader:
        assert sum(m.is_rx for m in reader) == frames  # every frame in the log
