"""The echo filter drops only echoes of frames it sent: a stranger copying its marker is seen.

udp_multicast puts the echo filter's marker in every datagram, so anyone on the group can copy
it. A marked frame that matches no outstanding send is delivered (logged, given to the node)
and counted as a forged echo, in the filter and in the runner's statistics.
"""

from __future__ import annotations

import logging
import queue
from pathlib import Path

import can
import pytest

from tests.vbus.multicast_bus import MulticastLike
from tests.vbus.wall_dummy_node import PingNode
from vbus.busconfig import ECHO_OUTSTANDING_MAX, EchoFilterBus
from vbus.clock import MonotonicClock
from vbus.wall import WallRunner, WallStats

MS = 1_000_000
FORGED_ID = 0x7F0


def _frame(ident: int, payload: bytes, channel: str | None = None) -> can.Message:
    return can.Message(arbitration_id=ident, data=payload, is_extended_id=False, channel=channel)


def _drain(bus: can.BusABC) -> list[can.Message]:
    received = []
    while (msg := bus.recv(timeout=0.05)) is not None:
        received.append(msg)
    return received


def _run(node: PingNode, bus: can.BusABC, peer: can.BusABC, log: Path | None, ms: int) -> WallStats:
    """``node`` run ``ms`` on ``bus`` (logged to ``log``); both buses shut down after."""
    runner = WallRunner(node, bus, MonotonicClock(), log, max_duration_ns=ms * MS)
    try:
        return runner.run()
    finally:
        bus.shutdown()
        peer.shutdown()


def test_a_marked_frame_it_did_not_send_is_delivered_and_counted(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # Only what this bus sent is an own echo: a stranger's frame carrying the marker is
    # delivered, and counted as forged, not as an echo.
    members: list[queue.Queue[can.Message]] = []
    mine = EchoFilterBus(MulticastLike(members))
    stranger = MulticastLike(members)  # a plain member of the group: sends what it likes
    try:
        for k in range(2):
            mine.send(_frame(0x100, bytes([k])))
        for k in range(3):
            stranger.send(_frame(FORGED_ID, bytes([0xEE, k]), channel=mine.marker))
        with caplog.at_level(logging.WARNING, logger="vbus.busconfig"):
            received = _drain(mine)
    finally:
        mine.shutdown()
        stranger.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in received] == [
        (FORGED_ID, bytes([0xEE, k])) for k in range(3)
    ]
    assert mine.own_echoes_dropped == 2
    assert mine.forged_echoes == 3
    assert mine.outstanding_echoes == 0
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "echo marker" in warnings[0], warnings


@pytest.mark.parametrize("forged_first", [False, True], ids=["echo-first", "forgery-first"])
def test_a_marked_copy_of_a_frame_in_flight_leaves_one_of_the_two_delivered(
    forged_first: bool,
) -> None:
    members: list[queue.Queue[can.Message]] = []
    mine = EchoFilterBus(MulticastLike(members))
    stranger = MulticastLike(members)
    ours = _frame(0x100, b"\x01\x02")
    copy = _frame(0x100, b"\x01\x02", channel=mine.marker)  # byte-identical, our marker
    try:
        if forged_first:
            # Queued before our echo, the copy takes the echo's place; the echo comes as forged.
            mine.send(ours)
            echo = members[0].get_nowait()  # our echo, out of the way for a moment
            stranger.send(copy)
            members[0].put(echo)
        else:
            mine.send(ours)
            stranger.send(copy)
        received = _drain(mine)
    finally:
        mine.shutdown()
        stranger.shutdown()
    assert [(m.arbitration_id, bytes(m.data)) for m in received] == [(0x100, b"\x01\x02")]
    assert (mine.own_echoes_dropped, mine.forged_echoes, mine.outstanding_echoes) == (1, 1, 0)


class _NoEcho(can.BusABC):
    """A bus that loses every echo: sends go nowhere; ``incoming`` is what recv returns."""

    def __init__(self) -> None:
        self.incoming: queue.Queue[can.Message] = queue.Queue()
        super().__init__(channel="lossy")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        try:
            return self.incoming.get(timeout=timeout), False
        except queue.Empty:
            return None, False


def test_lost_echoes_are_forgotten_after_a_bounded_number_of_sends() -> None:
    inner = _NoEcho()
    mine = EchoFilterBus(inner)
    extra = 10
    try:
        for k in range(ECHO_OUTSTANDING_MAX + extra):
            mine.send(_frame(0x100, k.to_bytes(2, "little")))
        assert mine.outstanding_echoes == ECHO_OUTSTANDING_MAX  # bounded, however many are lost
        # A marked copy of a frame whose echo was forgotten is a stranger's frame again; one of
        # a frame still awaited is taken for its echo (a frame identical to one we sent).
        forgotten = _frame(0x100, (extra - 1).to_bytes(2, "little"), channel=mine.marker)
        awaited = _frame(0x100, extra.to_bytes(2, "little"), channel=mine.marker)
        inner.incoming.put(forgotten)
        inner.incoming.put(awaited)
        received = _drain(mine)
    finally:
        mine.shutdown()
    assert [bytes(m.data) for m in received] == [(extra - 1).to_bytes(2, "little")]
    assert (mine.own_echoes_dropped, mine.forged_echoes) == (1, 1)
    assert mine.outstanding_echoes == ECHO_OUTSTANDING_MAX - 1
    assert mine.echoes_forgotten == extra  # counted, not lost unseen


def test_a_send_that_raises_awaits_no_echo() -> None:
    class Refusing(_NoEcho):
        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            raise can.CanOperationError("Transmit buffer full")

    mine = EchoFilterBus(Refusing())
    try:
        with pytest.raises(can.CanOperationError):
            mine.send(_frame(0x100, b"\x01"))
        assert mine.outstanding_echoes == 0
    finally:
        mine.shutdown()


def test_an_echo_read_before_the_send_returns_is_still_our_own() -> None:
    """udp_multicast queues the loopback copy inside ``sendto``: a ``recv`` in another thread
    (or a send that returns late) reads the echo before the send has returned. Before, the
    echo was awaited only after the send, so it was delivered as a stranger's forged echo."""
    read_meanwhile: list[can.Message | None] = []

    class EchoesBeforeReturning(MulticastLike):
        def send(self, msg: can.Message, timeout: float | None = None) -> None:
            super().send(msg, timeout)
            read_meanwhile.append(mine.recv(timeout=0))  # the other thread's read

    mine = EchoFilterBus(EchoesBeforeReturning())
    try:
        mine.send(_frame(0x100, b"\x01"))
        assert read_meanwhile == [None]  # the echo was ours: dropped, nothing delivered
        assert (mine.own_echoes_dropped, mine.forged_echoes, mine.outstanding_echoes) == (1, 0, 0)
    finally:
        mine.shutdown()


def test_the_runner_logs_delivers_and_counts_forged_echoes(tmp_path: Path) -> None:
    # The test engineer's view: frames a stranger sent with our marker are in the log, reach
    # the node, and are counted as forged (not dropped unseen as our own echoes).
    members: list[queue.Queue[can.Message]] = []
    bus = EchoFilterBus(MulticastLike(members))
    stranger = MulticastLike(members)
    forged = [bytes([0xEE, k]) for k in range(5)]
    for payload in forged:
        stranger.send(_frame(FORGED_ID, payload, channel=bus.marker))
    node = PingNode(period_ns=5 * MS)
    log_path = tmp_path / "victim.log"
    stats = _run(node, bus, stranger, log_path, 60)
    assert stats.forged_echoes == len(forged)
    assert [(f.arbitration_id, f.data) for f, _ in node.received] == [
        (FORGED_ID, payload) for payload in forged
    ]
    assert stats.frames_rx == len(forged)
    assert stats.frames_tx == stats.ticks > 0
    # Every frame sent had its echo dropped, except those still in flight at the end.
    assert stats.own_echoes_dropped + bus.outstanding_echoes == stats.frames_tx
    assert stats.echoes_forgotten == bus.echoes_forgotten == 0
    assert f"forged echoes {len(forged)}" in stats.summary()
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert [bytes(m.data) for m in logged if m.is_rx] == forged
    assert sum(not m.is_rx for m in logged) == stats.frames_tx


def test_a_poll_reads_past_our_echoes_to_the_frame_behind_them() -> None:
    # recv(0) asks for a frame if one is waiting: one waits behind our echoes, so it is given
    # (a poll that returned None there told the runner the bus was empty: it sent on, not
    # reading, and its echoes piled up until the oldest were forgotten).
    members: list[queue.Queue[can.Message]] = []
    mine = EchoFilterBus(MulticastLike(members))
    peer = MulticastLike(members)
    try:
        for k in range(3):
            mine.send(_frame(0x100, bytes([k])))
        peer.send(_frame(0x200, b"\x01"))
        got = mine.recv(timeout=0)
        assert got is not None and (got.arbitration_id, bytes(got.data)) == (0x200, b"\x01")
        assert mine.recv(timeout=0) is None  # nothing left but nothing
        mine.send(_frame(0x100, b"\x09"))
        assert mine.recv(timeout=0.01) is None  # only an echo: the wait ends empty
    finally:
        mine.shutdown()
        peer.shutdown()
    assert (mine.own_echoes_dropped, mine.forged_echoes, mine.outstanding_echoes) == (4, 0, 0)


def test_a_node_sending_as_fast_as_it_can_sees_no_forged_echo() -> None:
    # A node whose every tick is overdue (period 1 us) sends as fast as it can while a peer
    # sends too: every echo comes back, none is forgotten, none is taken for a forgery.
    members: list[queue.Queue[can.Message]] = []
    bus = EchoFilterBus(MulticastLike(members))
    peer = MulticastLike(members)
    for k in range(50):
        peer.send(_frame(0x300, bytes([k])))
    node = PingNode(period_ns=1_000)
    stats = _run(node, bus, peer, None, 300)
    assert stats.frames_tx > 4 * ECHO_OUTSTANDING_MAX  # more than the record could hold
    assert stats.forged_echoes == 0
    assert stats.echoes_forgotten == 0
    assert stats.own_echoes_dropped + bus.outstanding_echoes == stats.frames_tx
    assert len(node.received) == 50
