"""The reaction path: settle() after the answer, the frozen heap, the echo filter's wait."""

from __future__ import annotations

import gc
import time
from pathlib import Path

import can
import pytest

from dbc.frame import Frame
from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.multicast_bus import MulticastLike
from tests.vbus.test_runner_fake_clock import ScriptedBus
from vbus.busconfig import EchoFilterBus
from vbus.clock import FakeClock
from vbus.errors import VbusError
from vbus.log import open_log_writer
from vbus.wall import TX_TIMESTAMP_S, WallRunner

MS = 1_000_000


class SettlingNode:
    """Answers every frame; records the order of answer and settle, and the collector state."""

    def __init__(self, bus: ScriptedBus) -> None:
        self.bus = bus
        self.log: list[str] = []
        self.frozen_while_running: list[int] = []

    def next_deadline_ns(self) -> int:
        return 10**15

    def on_tick(self, now_ns: int) -> list[Frame]:
        return []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        self.frozen_while_running.append(gc.get_freeze_count())
        self.log.append(f"frame, {len(self.bus.sent)} sent")
        return [Frame(0x200, frame.data)]

    def settle(self) -> None:
        self.log.append(f"settle, {len(self.bus.sent)} sent")


def test_settle_runs_after_the_answer_is_sent_and_the_heap_is_frozen_meanwhile(
    tmp_path: Path,
) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    stamp_s = [(OFFSET_NS + k * MS) / 1e9 for k in (1, 2)]
    arrivals = [
        (k * MS, can.Message(arbitration_id=0x100, data=bytes([k]), timestamp=stamp_s[k - 1]))
        for k in (1, 2)
    ]
    bus = ScriptedBus(clock, arrivals=arrivals)
    node = SettlingNode(bus)
    before = gc.get_freeze_count()
    log_path = tmp_path / "run.log"
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=5 * MS)  # type: ignore[arg-type]
    try:
        runner.run()
    finally:
        bus.shutdown()
    assert node.log == ["frame, 0 sent", "settle, 1 sent", "frame, 1 sent", "settle, 2 sent"]
    assert all(count > 0 for count in node.frozen_while_running)
    assert gc.get_freeze_count() == before  # undone at the end
    # Sent frames are logged at the time of the event they answer (no clock read of their
    # own); the messages handed to the bus carry python-can's default stamp, which every
    # interface can pack (the serial one cannot pack a realtime stamp).
    assert [m.timestamp for _, m in bus.sent] == [TX_TIMESTAMP_S] * 2 == [0.0, 0.0]
    with can.LogReader(log_path) as reader:
        logged = [(m.is_rx, round(m.timestamp * 1e6)) for m in reader]
    arrived_us = [round(m.timestamp * 1e6) for _, m in arrivals]  # (candump: microseconds)
    assert logged == [(rx, stamp) for stamp in arrived_us for rx in (True, False)]


def test_a_log_that_cannot_be_opened_leaves_the_heap_unfrozen(tmp_path: Path) -> None:
    # The heap was frozen before the log was opened, outside the try that undoes it: a run
    # refused for its log (another run holding it, a planted link) left every object alive
    # then in the permanent generation of the process (its cyclic garbage never collected),
    # which a campaign or a test session that goes on would keep.
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = ScriptedBus(clock, arrivals=[])
    log_path = tmp_path / "held.log"
    holder = open_log_writer(log_path)  # another run, still writing
    before = gc.get_freeze_count()
    runner = WallRunner(SettlingNode(bus), bus, clock, log_path, max_duration_ns=5 * MS)  # type: ignore[arg-type]
    try:
        with pytest.raises(VbusError, match="another process is writing this log"):
            runner.run()
    finally:
        holder.stop()
        bus.shutdown()
    assert gc.get_freeze_count() == before


def test_echo_filter_waits_out_the_timeout_after_dropping_an_echo() -> None:
    bus = EchoFilterBus(MulticastLike())
    try:
        bus.send(can.Message(arbitration_id=1, data=b"\x01", is_extended_id=False))
        start = time.monotonic()
        assert bus.recv(timeout=0.05) is None  # the echo does not end the wait...
        waited = time.monotonic() - start
        assert 0.04 <= waited < 1.0  # ...which lasts the timeout, not more
        assert bus.own_echoes_dropped == 1
        peer = can.Message(arbitration_id=2, data=b"\x02", is_extended_id=False, channel="x")
        bus.send(can.Message(arbitration_id=1, data=b"\x01", is_extended_id=False))
        bus._inner.send(peer)
        got = bus.recv(timeout=1.0)
        assert got is not None and got.arbitration_id == 2  # behind an echo, still delivered
        assert bus.recv(timeout=0.0) is None
    finally:
        bus.shutdown()


def test_echo_filter_honours_filters_set_on_it() -> None:
    bus = EchoFilterBus(MulticastLike())
    try:
        bus.set_filters([{"can_id": 0x2, "can_mask": 0x7FF, "extended": False}])
        for arbitration_id in (1, 2):
            bus._inner.send(can.Message(arbitration_id=arbitration_id, is_extended_id=False))
        got = bus.recv(timeout=0.2)
        assert got is not None and got.arbitration_id == 2
    finally:
        bus.shutdown()
