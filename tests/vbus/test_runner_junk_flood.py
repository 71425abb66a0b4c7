"""A flood of undecodable datagrams is traffic, not a bus that is gone.

When a hostile sender floods a udp_multicast group, the socket's receive buffer fills with
junk and the kernel drops the genuine datagrams: for as long as the flood lasts, every receive
returns junk (python-can raises ``CanOperationError`` "could not unpack received message"). The
bus is there (data keeps arriving), so the run must go on and tick on time: "bus gone" is for
an interface that fails, else anyone who can send a datagram ends the node from outside.
"""

from __future__ import annotations

from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.test_runner_hostile_bus import (
    MS,
    EventBus,
    _socket_error,
    _undecodable,
)
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.wall import (
    BUS_GONE,
    BUS_GONE_NS,
    DRAIN_MAX_FRAMES,
    INTERFACE_RETRY_NS,
    WallRunner,
)

#: Time one junk datagram takes to be read and refused (a host like this one: ~10-20 µs).
JUNK_READ_NS = 20_000


def test_a_junk_flood_longer_than_bus_gone_does_not_end_the_run() -> None:
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)

    def junk() -> None:
        clock.advance(JUNK_READ_NS)
        _undecodable()

    node = PingNode(period_ns=10 * MS)
    duration_ns = 2 * BUS_GONE_NS
    bus = EventBus(clock, [], tail=junk)  # every receive returns junk, at once
    stats = WallRunner(node, bus, clock, max_duration_ns=duration_ns).run()
    bus.shutdown()
    assert stats.stop_reason == "max duration", stats.summary()
    assert stats.rx_dropped["undecodable"] >= duration_ns // JUNK_READ_NS // 2
    # The flood never held a tick off: one per period, none later than the drain's bound of
    # reads before an overdue tick (the bus is never found empty, so each tick drains first).
    assert stats.ticks == duration_ns // (10 * MS)
    assert stats.max_lateness_ns <= (DRAIN_MAX_FRAMES + 1) * JUNK_READ_NS


def test_interface_errors_between_junk_datagrams_still_end_the_run() -> None:
    # An interface that fails, with junk in between, is still gone: the junk does not hide it.
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    turn = [0]

    def failing() -> None:
        turn[0] += 1
        clock.advance(JUNK_READ_NS)
        if turn[0] % 2:
            _socket_error()
        _undecodable()

    bus = EventBus(clock, [], tail=failing)
    stats = WallRunner(PingNode(), bus, clock, max_duration_ns=4 * BUS_GONE_NS).run()
    bus.shutdown()
    assert stats.stop_reason == BUS_GONE, stats.summary()


def test_a_failing_interface_does_not_make_ticks_late() -> None:
    # After an interface error the runner waits before the next receive (not to spin on it),
    # but never past the node's deadline: a tick due 0.3 ms into that wait is on time.
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS + 300_000)  # deadlines off the 1 ms retry grid
    bus = EventBus(clock, [], tail=_socket_error)
    duration_ns = BUS_GONE_NS // 2  # failing, but not yet gone
    stats = WallRunner(node, bus, clock, max_duration_ns=duration_ns).run()
    bus.shutdown()
    assert stats.stop_reason == "max duration", stats.summary()
    assert stats.rx_dropped["interface_error"] > 0
    assert stats.ticks == len(node.tick_times) > 90
    assert stats.max_lateness_ns <= INTERFACE_RETRY_NS // 10, stats.summary()
