"""The runner's log on disk lags the run by at most 100 ms, and reads back while it is written.

A fake clock and a node that sends a frame every 10 ms: at each of its ticks the test reads the
log file as another process would after a SIGKILL of this one (a new reader of the file, the
writer never stopped) and finds every frame stamped at least horizon + flush period
(``LOG_HORIZON_S`` + ``LOG_FLUSH_PERIOD_NS`` = 100 ms) before the tick, in order. A BLF file is
read back with the right absolute timestamps (its header is rewritten at each flush); without
that, a killed BLF file holds its objects in one unwritten container, and its header's start
time is unset.
"""

from __future__ import annotations

from pathlib import Path

import can
import pytest

from dbc.frame import Frame
from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.wall import LOG_FLUSH_PERIOD_NS, LOG_HORIZON_S, WallRunner

MS = 1_000_000
BOUND_NS = round(LOG_HORIZON_S * 1e9) + LOG_FLUSH_PERIOD_NS


class QuietBus(can.BusABC):
    """Nothing to receive: ``recv(timeout)`` moves the fake clock by the timeout."""

    def __init__(self, clock: FakeClock) -> None:
        self._clock = clock
        super().__init__(channel="quiet")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        assert timeout is not None
        self._clock.advance(round(timeout * 1e9))
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        raise AssertionError("recv is overridden")


def _on_disk(path: Path) -> list[can.Message]:
    """What a reader finds in the file now (a torn last candump line left out)."""
    if path.suffix == ".log":
        text = path.read_text()
        whole = path.with_name("whole.log")
        whole.write_text(text[: text.rfind("\n") + 1])
        path = whole
    if path.stat().st_size == 0:
        return []
    with can.LogReader(str(path)) as reader:
        return list(reader)


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_the_log_on_disk_is_never_more_than_100_ms_behind(tmp_path: Path, suffix: str) -> None:
    assert BOUND_NS == 100 * MS
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    log_path = tmp_path / f"run{suffix}"
    lags: list[int] = []

    class Checking(PingNode):
        def on_tick(self, now_ns: int) -> list[Frame]:
            sent = len(self.tick_times)  # frames sent so far, one per tick, stamped k * 10 ms
            if sent:
                stamps = [round(m.timestamp * 1e9) - OFFSET_NS for m in _on_disk(log_path)]
                # BLF stores times relative to a start truncated to the ms: ±1 ms.
                expected = [k * 10 * MS for k in range(len(stamps))]
                assert stamps == pytest.approx(expected, abs=1 * MS)
                newest_sent_ns = (sent - 1) * 10 * MS
                newest_on_disk_ns = stamps[-1] if stamps else -10 * MS
                lags.append(newest_sent_ns - newest_on_disk_ns)
            return super().on_tick(now_ns)

    node = Checking(period_ns=10 * MS)
    bus = QuietBus(clock)
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=1_000 * MS, poll_window_ns=0)
    runner.run()
    bus.shutdown()
    assert len(lags) == 99
    # What a kill at any tick would lose: less than 100 ms of the frames sent.
    assert max(lags) <= BOUND_NS, lags
    # ...and the flush is what bounds it: the lag reaches the horizon between flushes.
    assert max(lags) >= round(LOG_HORIZON_S * 1e9)
    with can.LogReader(str(log_path)) as reader:
        assert len(list(reader)) == 100  # closed at the end: every frame
