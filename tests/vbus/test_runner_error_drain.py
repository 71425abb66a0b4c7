"""A run that the node's exception ends still logs and counts the frames waiting on the bus.

python-can's ``virtual`` bus (a channel per test) holds a peer's frames in the node bus's queue
until they are read: ``N + M`` frames sent before the run, a node that raises at its ``N``-th
leaves ``M`` behind it. They are read as at a stop (logged as received, counted in
``rx_drained_at_stop``, never given to the node), and the node's exception then propagates
unchanged: the same object, its traceback still ending in the node.
"""

from __future__ import annotations

import signal
import traceback
from pathlib import Path

import can
import pytest

from dbc.frame import Frame
from tests.vbus.clocked_bus import OFFSET_NS, ClockedBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.cli_common import StopSignalError
from vbus.clock import FakeClock, MonotonicClock
from vbus.errors import NodeError
from vbus.log import read_messages
from vbus.wall import WallRunner

MS = 1_000_000
PEER_ID = 0x321


class NodeFaultError(RuntimeError):
    """What the failing node raises."""


class RaisesAtFrame(PingNode):
    """Raises :class:`NodeFaultError` when given its ``fail_at``-th frame (from 1)."""

    fail_at = 1

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        super().on_frame(frame, now_ns)
        if len(self.received) == self.fail_at:
            raise NodeFaultError(f"fault at frame {self.fail_at}")
        return []


def _peer_frames(count: int) -> list[can.Message]:
    return [
        can.Message(arbitration_id=PEER_ID, data=bytes([k & 0xFF, k >> 8]), is_extended_id=False)
        for k in range(count)
    ]


def _logged_rx(path: Path) -> list[bytes]:
    return [bytes(m.data) for m in read_messages(path) if m.arbitration_id == PEER_ID]


def _run_failing(
    channel: str, node: PingNode, count: int, log_path: Path | None
) -> tuple[WallRunner, BaseException]:
    """``node`` on a virtual bus whose queue holds ``count`` frames of a peer; the run must
    raise: the runner and what it raised."""
    node_bus = can.Bus(interface="virtual", channel=f"error-drain-{channel}")
    peer = can.Bus(interface="virtual", channel=f"error-drain-{channel}")
    try:
        for msg in _peer_frames(count):
            peer.send(msg)
        runner = WallRunner(node, node_bus, MonotonicClock(), log_path=log_path, poll_window_ns=0)
        with pytest.raises(BaseException) as raised:
            runner.run()
        return runner, raised.value
    finally:
        node_bus.shutdown()
        peer.shutdown()


def _run_raising(
    node: PingNode,
    bus: ClockedBus,
    clock: FakeClock,
    log_path: Path | None,
    expected: type[BaseException],
    match: str | None = None,
) -> tuple[WallRunner, BaseException]:
    """``node`` on ``bus`` and its ``clock``; the run must raise ``expected`` (matching
    ``match``): the runner and what it raised."""
    runner = WallRunner(node, bus, clock, log_path=log_path, poll_window_ns=0)
    try:
        with pytest.raises(expected, match=match) as raised:
            runner.run()
    finally:
        bus.shutdown()
    return runner, raised.value


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
@pytest.mark.parametrize(("fail_at", "behind"), [(1, 40), (7, 13)])
def test_frames_behind_a_node_that_raises_are_logged_and_counted(
    tmp_path: Path, request: pytest.FixtureRequest, suffix: str, fail_at: int, behind: int
) -> None:
    node = type("Node", (RaisesAtFrame,), {"fail_at": fail_at})(period_ns=1_000 * MS)
    log_path = tmp_path / f"node{suffix}"
    runner, exc = _run_failing(request.node.name, node, fail_at + behind, log_path)
    assert type(exc) is NodeFaultError and str(exc) == f"fault at frame {fail_at}"
    # The traceback is the node's: its last frame is the raise in on_frame.
    assert traceback.extract_tb(exc.__traceback__)[-1].name == "on_frame"
    assert len(node.received) == fail_at  # none of those behind it was given to the node
    stats = runner.stats
    assert stats.frames_rx == fail_at
    assert stats.rx_drained_at_stop == behind
    assert stats.stop_reason == "error"
    assert f"drained at stop {behind} " in stats.summary()
    assert _logged_rx(log_path) == [bytes(m.data) for m in _peer_frames(fail_at + behind)]


class RaisesGiven(PingNode):
    """Raises ``self.raised`` when given its 3rd frame."""

    raised: BaseException = NodeFaultError()

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        super().on_frame(frame, now_ns)
        if len(self.received) == 3:
            raise self.raised
        return []


@pytest.mark.parametrize(
    "raised",
    [KeyboardInterrupt(), StopSignalError(signal.SIGTERM), SystemExit(143)],
    ids=["KeyboardInterrupt", "StopSignalError", "SystemExit"],
)
def test_a_run_ended_by_a_base_exception_drains_too(
    tmp_path: Path, request: pytest.FixtureRequest, raised: BaseException
) -> None:
    # Ctrl-C without a handler, a stop signal under stop_signals_raise, the third stop signal's
    # SystemExit: the frames waiting are logged and counted, the exception propagates as is.
    node = RaisesGiven(period_ns=1_000 * MS)
    node.raised = raised
    log_path = tmp_path / "node.log"
    runner, exc = _run_failing(request.node.name, node, 3 + 11, log_path)
    assert exc is raised
    assert traceback.extract_tb(exc.__traceback__)[-1].name == "on_frame"
    stats = runner.stats
    assert (stats.frames_rx, stats.rx_drained_at_stop) == (3, 11)
    assert stats.stop_reason == "error" and stats.stop_detail.startswith(type(raised).__name__)
    assert _logged_rx(log_path) == [bytes(m.data) for m in _peer_frames(3 + 11)]


def test_without_a_log_the_frames_are_counted(request: pytest.FixtureRequest) -> None:
    runner, exc = _run_failing(request.node.name, RaisesAtFrame(period_ns=1_000 * MS), 9, None)
    assert isinstance(exc, NodeFaultError)
    assert runner.stats.rx_drained_at_stop == 8


class QueueBus(ClockedBus):
    """A bus on a fake clock holding ``waiting`` frames (stamped now as they are read); an empty
    receive lasts its timeout."""

    def __init__(self, clock: FakeClock, channel: str, waiting: int) -> None:
        super().__init__(clock, channel)
        self.waiting = [bytes([k]) for k in range(waiting)]

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if not self.waiting:
            self._clock.advance(round((timeout or 0.0) * 1e9))
            return None
        stamp_s = (self._clock.now_ns() + OFFSET_NS) / 1e9
        data = self.waiting.pop(0)
        return can.Message(arbitration_id=PEER_ID, data=data, is_extended_id=False,
                           timestamp=stamp_s)  # fmt: skip


class StuckDeadline(PingNode):
    """Never moves its deadline after a tick: the runner's own :class:`NodeError`."""

    def on_tick(self, now_ns: int) -> list[Frame]:
        self.tick_times.append(now_ns)
        return []


def test_the_runners_node_error_drains_too(tmp_path: Path) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = QueueBus(clock, "stuck", 3)
    node = StuckDeadline(period_ns=1_000 * MS)
    runner, _ = _run_raising(node, bus, clock, tmp_path / "n.log", NodeError, "did not advance")
    assert runner.stats.rx_drained_at_stop == 3 - len(node.received)
    assert len(_logged_rx(tmp_path / "n.log")) == 3


class BrokenAfterRaise(QueueBus):
    """A bus whose receive raises what no backend raises once the node has failed."""

    broken = False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.broken:
            raise RuntimeError("the bus broke as well")
        return super().recv(timeout)


class BreaksTheBus(PingNode):
    bus: BrokenAfterRaise | None = None

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        assert self.bus is not None
        self.bus.broken = True
        raise NodeFaultError("first")


def test_a_drain_that_fails_never_replaces_the_nodes_exception(
    caplog: pytest.LogCaptureFixture,
) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = BrokenAfterRaise(clock, "broken", 2)
    node = BreaksTheBus(period_ns=1_000 * MS)
    node.bus = bus
    runner, raised = _run_raising(node, bus, clock, None, NodeFaultError, r"^first$")
    assert raised.__context__ is None  # nothing of the drain's failure hangs on it
    assert runner.stats.rx_drained_at_stop == 0
    (warning,) = [r.getMessage() for r in caplog.records if r.levelname == "WARNING"]
    assert warning.startswith("reading the frames waiting on the bus after the run's error")
    assert "RuntimeError: the bus broke as well" in warning


class StallBus(ClockedBus):
    """A bus on a fake clock whose first blocking receive stalls the process ``stall_ns`` and
    returns nothing; meanwhile ``count`` frames arrived, stamped before the stall's end, and
    one more stamped 1 ms after it (read by the drain before the overdue tick, given after)."""

    def __init__(self, clock: FakeClock, count: int, stall_ns: int = 30 * MS) -> None:
        super().__init__(clock, "stall")
        self._count = count
        self._stall_ns = stall_ns
        self.waiting: list[can.Message] = []
        self.stalled = False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.waiting:
            return self.waiting.pop(0)
        if timeout and not self.stalled:
            self.stalled = True
            start = self._clock.now_ns()
            self._clock.advance(self._stall_ns)
            stamps = [start + (k + 1) * MS for k in range(self._count)]
            stamps.append(self._clock.now_ns() + MS)
            self.waiting = [
                can.Message(
                    arbitration_id=PEER_ID,
                    data=bytes([k]),
                    is_extended_id=False,
                    timestamp=(t + OFFSET_NS) / 1e9,
                )
                for k, t in enumerate(stamps)
            ]
            return None
        self._clock.advance(round((timeout or 0.0) * 1e9))
        return None


class FailsAfterStall(PingNode):
    """Raises at its ``fail_at``-th frame, or (``fail_at`` 0) at its second tick."""

    fail_at = 0

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        super().on_frame(frame, now_ns)
        if len(self.received) == self.fail_at:
            raise NodeFaultError("at a drained frame")
        return []

    def on_tick(self, now_ns: int) -> list[Frame]:
        if self.fail_at == 0 and self.tick_times:
            raise NodeFaultError("at the overdue tick")
        return super().on_tick(now_ns)


@pytest.mark.parametrize(
    ("fail_at", "given", "behind"),
    [
        (2, 2, 4),  # at the second of 5 drained frames: 3 of them and the one held behind it
        (0, 5, 1),  # at the tick after the drain: the frame held for after the tick
    ],
)
def test_frames_read_ahead_of_a_node_that_raises_are_logged_and_counted(
    tmp_path: Path, fail_at: int, given: int, behind: int
) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = StallBus(clock, 5)
    node = type("Node", (FailsAfterStall,), {"fail_at": fail_at})(period_ns=10 * MS)
    runner, _ = _run_raising(node, bus, clock, tmp_path / "n.log", NodeFaultError)
    assert bus.stalled  # the drain after a stall ran
    assert len(node.received) == given
    assert runner.stats.drained_frames == given  # those given, none counted twice
    assert runner.stats.rx_drained_at_stop == behind
    assert _logged_rx(tmp_path / "n.log") == [bytes([k]) for k in range(6)]


class BreaksMidDrain(StallBus):
    """A :class:`StallBus` whose receive raises what no backend raises at the 4th read of the
    drain after the stall, once; the frames are still there after it."""

    reads = 0

    def recv(self, timeout: float | None = None) -> can.Message | None:
        if self.waiting:
            self.reads += 1
            if self.reads == 4:
                raise RuntimeError("the bus broke mid-drain")
        return super().recv(timeout)


def test_frames_read_before_the_bus_raises_mid_drain_are_logged(tmp_path: Path) -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = BreaksMidDrain(clock, 5)
    node = PingNode(period_ns=10 * MS)
    runner, _ = _run_raising(node, bus, clock, tmp_path / "n.log", RuntimeError, "mid-drain")
    assert node.received == [] and runner.stats.drained_frames == 0
    # The 3 read before the exception, then the 3 the stop's drain reads after it.
    assert runner.stats.rx_drained_at_stop == 6
    assert _logged_rx(tmp_path / "n.log") == [bytes([k]) for k in range(6)]


class InterruptedAgain(QueueBus):
    """A bus whose drain is cut by a second Ctrl-C after ``drained`` frames."""

    node: RaisesGiven | None = None
    drained = 2

    def recv(self, timeout: float | None = None) -> can.Message | None:
        assert self.node is not None
        if len(self.node.received) == 3 and len(self.waiting) == 10 - 3 - self.drained:
            raise KeyboardInterrupt("second")
        return super().recv(timeout)


def test_one_more_interrupt_ends_the_drain_where_it_is(tmp_path: Path) -> None:
    # The exit at once that a further signal asks for: the drain is cut, the log still closed.
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    bus = InterruptedAgain(clock, "again", 10)
    node = bus.node = RaisesGiven(period_ns=1_000 * MS)
    first = node.raised = KeyboardInterrupt("first")
    runner, raised = _run_raising(node, bus, clock, tmp_path / "n.log", KeyboardInterrupt, "second")
    assert raised.__context__ is first
    assert runner.stats.rx_drained_at_stop == 2
    assert len(_logged_rx(tmp_path / "n.log")) == 3 + 2
