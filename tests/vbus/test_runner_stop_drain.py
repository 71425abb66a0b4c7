"""Frames waiting on the bus when a run ends are logged and counted, never given to the node.

python-can's ``virtual`` bus (a channel per test) holds the frames a peer sent in the node
bus's queue until they are read: frames sent before the run are waiting when it ends at once
(a stop requested before it starts, or its stop condition met by the first frame). A flood
that never ends (a fake bus on a fake clock) shows the read bounded in frames and in time.
"""

from __future__ import annotations

from pathlib import Path

import can
import pytest

import vbus.wall
from tests.vbus.clocked_bus import OFFSET_NS, ClockedBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock, MonotonicClock
from vbus.wall import STOP_DRAIN_BUDGET_NS, STOP_DRAIN_MAX_FRAMES, WallRunner, WallStats

MS = 1_000_000
PEER_ID = 0x321


def _peer_frames(count: int) -> list[can.Message]:
    return [
        can.Message(arbitration_id=PEER_ID, data=bytes([k & 0xFF, k >> 8]), is_extended_id=False)
        for k in range(count)
    ]


def _logged_rx(path: Path) -> list[can.Message]:
    with can.LogReader(path) as reader:
        return [m for m in reader if m.arbitration_id == PEER_ID]


def _run_with_frames_waiting(
    channel: str,
    count: int,
    log_path: Path | None,
    *,
    stop_after_rx: int | None = None,
) -> tuple[PingNode, WallStats]:
    """A runner on a virtual bus whose queue already holds ``count`` frames of a peer. It
    finishes once the node has received ``stop_after_rx`` frames; None: its stop is requested
    before it runs (as a SIGTERM would be, the frames already in the queue)."""
    node_bus = can.Bus(interface="virtual", channel=f"stop-drain-{channel}")
    peer = can.Bus(interface="virtual", channel=f"stop-drain-{channel}")
    node = PingNode(period_ns=1_000 * MS)
    try:
        for msg in _peer_frames(count):
            peer.send(msg)
        limit = stop_after_rx
        stop_when = None if limit is None else (lambda: len(node.received) >= limit)
        runner = WallRunner(node, node_bus, MonotonicClock(), log_path=log_path,
                            stop_when=stop_when, poll_window_ns=0)  # fmt: skip
        if stop_when is None:
            runner.stop()
        return node, runner.run()
    finally:
        node_bus.shutdown()
        peer.shutdown()


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_frames_waiting_at_a_stop_request_are_logged_not_handled(
    tmp_path: Path, suffix: str, request: pytest.FixtureRequest
) -> None:
    log_path = tmp_path / f"node{suffix}"
    node, stats = _run_with_frames_waiting(request.node.name, 25, log_path)
    assert stats.stop_reason == "stopped"
    assert node.received == [] and node.tick_times == []  # the node was not called
    assert stats.frames_rx == 0
    assert stats.rx_drained_at_stop == 25
    assert "drained at stop 25" in stats.summary()
    logged = _logged_rx(log_path)
    assert [bytes(m.data) for m in logged] == [bytes(m.data) for m in _peer_frames(25)]
    assert all(m.is_rx for m in logged) or suffix == ".blf"  # (BLF keeps no direction here)


def test_frames_after_the_stop_condition_are_logged_not_handled(
    tmp_path: Path, request: pytest.FixtureRequest
) -> None:
    log_path = tmp_path / "node.log"
    node, stats = _run_with_frames_waiting(request.node.name, 5, log_path, stop_after_rx=1)
    assert stats.stop_reason == "finished"
    assert len(node.received) == 1 and stats.frames_rx == 1
    assert stats.rx_drained_at_stop == 4
    assert len(_logged_rx(log_path)) == 5  # the one handled and the four after the stop


def test_nothing_waiting_says_nothing(request: pytest.FixtureRequest) -> None:
    _, stats = _run_with_frames_waiting(request.node.name, 0, None)
    assert stats.rx_drained_at_stop == 0
    assert "drained at stop" not in stats.summary()


def test_the_drain_at_stop_is_bounded_in_frames(
    tmp_path: Path, request: pytest.FixtureRequest, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(vbus.wall, "STOP_DRAIN_MAX_FRAMES", 10)
    _, stats = _run_with_frames_waiting(request.node.name, 25, tmp_path / "n.log")
    assert stats.rx_drained_at_stop == 10
    assert len(_logged_rx(tmp_path / "n.log")) == 10


class FloodBus(ClockedBus):
    """A bus that always holds another frame; each read takes ``read_ns`` of the fake clock."""

    def __init__(self, clock: FakeClock, read_ns: int) -> None:
        super().__init__(clock, "flood")
        self._read_ns = read_ns
        self.reads = 0

    def recv(self, timeout: float | None = None) -> can.Message | None:
        self.reads += 1
        self._clock.advance(self._read_ns)
        return can.Message(
            arbitration_id=PEER_ID,
            data=b"\x01",
            is_extended_id=False,
            timestamp=(self._clock.now_ns() + OFFSET_NS) / 1e9,
        )


@pytest.mark.parametrize(
    ("read_ns", "expected"),
    [
        (1_000, STOP_DRAIN_MAX_FRAMES),  # fast reads: the frame bound ends it
        (1 * MS, STOP_DRAIN_BUDGET_NS // MS),  # slow reads: the time budget ends it
    ],
)
def test_a_flood_cannot_keep_a_stopping_run_alive(read_ns: int, expected: int) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = FloodBus(clock, read_ns)
    node = PingNode(period_ns=1_000 * MS)
    runner = WallRunner(node, bus, clock)
    runner.stop()
    try:
        stats = runner.run()
    finally:
        bus.shutdown()
    assert stats.rx_drained_at_stop == expected == bus.reads
    assert node.received == []
