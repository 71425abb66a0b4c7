"""WallRunner schedules on a fake clock: exact tick times, one tick after a stall, timestamps."""

from __future__ import annotations

import can
import pytest

from dbc.frame import Frame
from tests.vbus.clocked_bus import OFFSET_NS, ClockedBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.errors import NodeError
from vbus.wall import WallRunner

MS = 1_000_000


class ScriptedBus(ClockedBus):
    """A bus on a FakeClock: ``recv(timeout)`` moves the clock instead of waiting.

    ``stall_at_ns``/``stall_ns``: the first wait that reaches that time oversleeps by
    ``stall_ns`` (a host stall). ``arrivals``: (monotonic time, message) delivered at that time.
    """

    def __init__(
        self,
        clock: FakeClock,
        *,
        stall_at_ns: int | None = None,
        stall_ns: int = 0,
        arrivals: list[tuple[int, can.Message]] | None = None,
    ) -> None:
        super().__init__(clock, "scripted")
        self._stall_at_ns = stall_at_ns
        self._stall_ns = stall_ns
        self._arrivals = sorted(arrivals or [], key=lambda item: item[0])

    def recv(self, timeout: float | None = None) -> can.Message | None:
        target = self._wait_end_ns(timeout)
        if self._arrivals and self._arrivals[0][0] <= target:
            at, msg = self._arrivals.pop(0)
            self._clock.set(max(at, self._clock.now_ns()))
            return msg
        if self._stall_at_ns is not None and target >= self._stall_at_ns:
            target += self._stall_ns
            self._stall_at_ns = None
        self._clock.set(target)
        return None


def _run(node: PingNode, bus: ScriptedBus, clock: FakeClock, **kwargs: object) -> WallRunner:
    runner = WallRunner(node, bus, clock, **kwargs)  # type: ignore[arg-type]
    try:
        runner.run()
    finally:
        bus.shutdown()
    return runner


def test_ticks_land_on_absolute_deadlines() -> None:
    clock = FakeClock(start_ns=5 * MS, realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    runner = _run(node, ScriptedBus(clock), clock, max_duration_ns=100 * MS)
    assert node.tick_times == [k * 10 * MS for k in range(10)]
    assert runner.stats.stop_reason == "max duration"
    assert runner.stats.ticks == 10
    assert runner.stats.late_ticks == 0
    assert runner.stats.lateness_percentile_ns(99) <= 10_000


@pytest.mark.parametrize("naive", [False, True], ids=["node-skips-ahead", "naive-node"])
def test_late_wake_up_gives_one_tick_and_no_burst(naive: bool) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS, naive=naive)
    bus = ScriptedBus(clock, stall_at_ns=25 * MS, stall_ns=25 * MS)
    runner = _run(node, bus, clock, max_duration_ns=100 * MS)
    late = [t for t in node.tick_times if 20 * MS < t < 60 * MS]
    assert len(late) == 1, node.tick_times
    assert late[0] >= 50 * MS  # the stalled wait ended after the 30, 40, 50 ms deadlines
    after = [t for t in node.tick_times if t >= 60 * MS]
    assert after == [60 * MS, 70 * MS, 80 * MS, 90 * MS]
    assert len(bus.sent) == len(node.tick_times)
    assert runner.stats.late_ticks == 1
    # A naive node stays behind its own schedule; each of its past deadlines is deferred once.
    assert (runner.stats.stale_deadlines > 0) == naive


def test_frames_are_delivered_with_the_bus_timestamp_in_node_time() -> None:
    start = 3 * MS
    clock = FakeClock(start_ns=start, realtime_offset_ns=OFFSET_NS)
    stamp_node_ns = 12_345_678  # the frame hit the bus at this node time...
    arrival = start + stamp_node_ns + 400_000  # ...and reached us 0.4 ms later
    msg = can.Message(
        arbitration_id=0x321,
        data=b"\x01\x02",
        is_extended_id=False,
        timestamp=(OFFSET_NS + start + stamp_node_ns) / 1e9,
    )
    node = PingNode(period_ns=10 * MS)
    runner = _run(
        node, ScriptedBus(clock, arrivals=[(arrival, msg)]), clock, max_duration_ns=30 * MS
    )
    assert len(node.received) == 1
    frame, now_ns = node.received[0]
    assert frame == Frame(0x321, b"\x01\x02")
    assert abs(now_ns - stamp_node_ns) < 1_000  # float seconds since 1970 resolve ~0.2 us
    assert runner.stats.frames_rx == 1


def test_a_stamp_on_another_timebase_is_re_anchored_and_time_never_goes_back() -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    # A hardware adapter counting from its own power-up: seconds, not since 1970.
    early = can.Message(arbitration_id=1, data=b"", timestamp=42.0)
    later = can.Message(arbitration_id=2, data=b"", timestamp=42.003)
    node = PingNode(period_ns=10 * MS)
    bus = ScriptedBus(clock, arrivals=[(15 * MS, early), (18 * MS, later)])
    runner = _run(node, bus, clock, max_duration_ns=30 * MS)
    times = [t for _, t in node.received]
    assert times[0] == 15 * MS
    assert times[1] == pytest.approx(18 * MS, abs=10_000)
    assert runner.stats.rx_reanchored == 1


def test_stop_condition_ends_the_run() -> None:
    clock = FakeClock()
    node = PingNode(period_ns=10 * MS)
    runner = _run(node, ScriptedBus(clock), clock, stop_when=lambda: len(node.tick_times) >= 3)
    assert runner.stats.stop_reason == "finished"
    assert len(node.tick_times) == 3


def test_a_node_that_never_advances_its_deadline_is_an_error() -> None:
    class Stuck(PingNode):
        def next_deadline_ns(self) -> int | None:
            return 0

    clock = FakeClock()
    with pytest.raises(NodeError, match="did not advance"):
        _run(Stuck(), ScriptedBus(clock), clock, max_duration_ns=30 * MS)


def test_fake_clock_sleep_until_never_goes_back() -> None:
    clock = FakeClock(start_ns=10)
    clock.sleep_until(5)
    assert clock.now_ns() == 10
    clock.sleep_until(20)
    assert clock.now_ns() == 20
    with pytest.raises(ValueError):
        clock.advance(-1)
