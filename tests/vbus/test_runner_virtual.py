"""WallRunner on python-can's ``virtual`` bus, real clock: replies, timestamps, logs by suffix."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import can
import pytest

from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import MonotonicClock
from vbus.wall import WallRunner

MS = 1_000_000
REPLY_ID = 0x200


def _serve_replies(peer: can.BusABC, done: threading.Event, count: list[int]) -> None:
    """The peer: answer every node frame with its payload on REPLY_ID until ``done``."""
    while not done.is_set():
        msg = peer.recv(timeout=0.05)
        if msg is not None and msg.arbitration_id == 0x100:
            peer.send(can.Message(arbitration_id=REPLY_ID, data=msg.data, is_extended_id=False))
            count[0] += 1


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
def test_runner_exchanges_frames_and_logs_them(tmp_path: Path, suffix: str) -> None:
    channel = f"wall-{suffix[1:]}"
    node_bus = can.Bus(interface="virtual", channel=channel)
    peer = can.Bus(interface="virtual", channel=channel)
    done = threading.Event()
    replies = [0]
    server = threading.Thread(target=_serve_replies, args=(peer, done, replies), name="peer")
    server.start()
    node = PingNode(period_ns=2 * MS)
    log_path = tmp_path / f"run{suffix}"
    runner = WallRunner(
        node,
        node_bus,
        MonotonicClock(),
        log_path=log_path,
        stop_when=lambda: len(node.received) >= 40,
        max_duration_ns=20_000 * MS,
        log_channel="vcan0",
    )
    try:
        stats = runner.run()
    finally:
        done.set()
        server.join(timeout=5)
        node_bus.shutdown()
        peer.shutdown()
    assert stats.stop_reason == "finished"
    assert len(node.received) >= 40
    # Every reply came after the tick that caused it, and node time never went back.
    times = [t for _, t in node.received]
    assert times == sorted(times)
    first_tick = node.tick_times[0]
    assert all(first_tick <= t <= stats.duration_ns for t in times)
    # Lateness is measured; generous band only (shared 2-core host).
    assert stats.ticks == len(node.tick_times)
    assert stats.lateness_percentile_ns(50) < 20 * MS
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    # The replies given to the node, and those that were waiting when it finished: logged.
    received = stats.frames_rx + stats.rx_drained_at_stop
    assert len(logged) == stats.frames_tx + received
    tx = [m for m in logged if m.arbitration_id == 0x100]
    rx = [m for m in logged if m.arbitration_id == REPLY_ID]
    assert len(tx) == stats.frames_tx
    assert len(rx) == received
    assert [bytes(m.data) for m in tx[:3]] == [bytes([k, 0, 0]) for k in range(3)]
    if suffix == ".log":
        assert all(not m.is_rx for m in tx) and all(m.is_rx for m in rx)
    # Stamps checked by order only (a host stall moves them, never reorders them): each
    # direction in sending order, and every reply stamped after the request it answers (the
    # peer stamps its send; we stamp ours just before sending; 1 ms for the clock mapping).
    tx_s = [m.timestamp for m in tx]
    rx_s = [m.timestamp for m in rx]
    assert tx_s == sorted(tx_s) and rx_s == sorted(rx_s)
    sent_at = {bytes(m.data): m.timestamp for m in reversed(tx)}  # the first send of a payload
    assert all(m.timestamp >= sent_at[bytes(m.data)] - 1e-3 for m in rx)


def test_monotonic_clock_sleep_until_reaches_its_deadline() -> None:
    clock = MonotonicClock()
    misses = []
    for _ in range(20):
        deadline = clock.now_ns() + 2 * MS
        clock.sleep_until(deadline)
        misses.append(clock.now_ns() - deadline)
    assert min(misses) >= 0  # never early
    assert sorted(misses)[len(misses) // 2] < 5 * MS  # median, generous


def test_realtime_offset_maps_time_time() -> None:
    """now_ns() + offset lies between two time.time_ns() reads around it (a stall widens the
    bracket, it cannot break it; 1 ms for the offset's own measurement error)."""
    clock = MonotonicClock()
    offset = clock.realtime_offset_ns()
    before = time.time_ns()
    mapped = clock.now_ns() + offset
    after = time.time_ns()
    assert before - MS <= mapped <= after + MS
