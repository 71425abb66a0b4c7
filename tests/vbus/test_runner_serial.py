"""WallRunner on python-can's ``serial`` interface, over pyserial's ``loop://`` port.

The serial interface packs a message's timestamp as milliseconds in 32 bits: a frame stamped
on the realtime clock (1.7e12 ms) cannot be packed and its send raises. The runner hands the
bus messages stamped 0.0 (python-can's default) and keeps the true time in its log; a frame
received with that 0.0 (the sender's, passed on by the serial interface) is given the time it
was read.
"""

from __future__ import annotations

from pathlib import Path

import can

from tests.vbus.wall_dummy_node import PingNode
from vbus.busconfig import open_bus, resolve_bus_settings
from vbus.clock import MonotonicClock
from vbus.wall import WallRunner

MS = 1_000_000
FRAMES = 5


def test_the_runner_sends_on_the_serial_interface_and_logs_the_true_time(tmp_path: Path) -> None:
    # Before: every send raised "Timestamp is out of range" (counted in tx_errors), nothing
    # reached the port, and the node waited for frames until max_duration_ns.
    settings = resolve_bus_settings("serial", "loop://", environ={}, config_files=[])
    bus = open_bus(settings)  # loop://: what is written is read back
    node = PingNode(period_ns=10 * MS)
    log_path = tmp_path / "serial.log"
    runner = WallRunner(
        node,
        bus,
        MonotonicClock(),
        log_path,
        stop_when=lambda: len(node.received) >= FRAMES,
        max_duration_ns=5_000 * MS,
    )
    try:
        stats = runner.run()
    finally:
        bus.shutdown()
    assert stats.stop_reason == "finished", stats.summary()
    assert stats.tx_errors == 0
    assert stats.frames_tx == stats.ticks >= FRAMES
    # What came back over the port is what was sent, in order (id, extended, payload).
    sent = [bytes([k, 0, 0]) for k in range(len(node.received))]
    assert [(f.arbitration_id, f.is_extended_id, f.data) for f, _ in node.received] == [
        (0x100, False, payload) for payload in sent
    ]
    # The frames read back carry the 0.0 they were sent with: python-can's "no timestamp".
    # They get the time they were read. Before, each one re-anchored the realtime offset and
    # node time stood still at the first one's instant.
    assert stats.rx_unstamped == stats.frames_rx == len(node.received)
    assert stats.rx_reanchored == 0 and stats.rx_clamped == 0
    received_ns = [t for _, t in node.received]
    assert received_ns == sorted(received_ns) and len(set(received_ns)) == len(received_ns)
    # Every frame read back follows its own send (loop://: at once) and precedes the next tick
    # (the last one: the end of the run).
    bounds = [*node.tick_times[1:], stats.duration_ns]
    for k, t in enumerate(received_ns):
        assert node.tick_times[k] <= t <= bounds[k]
    # Logged on one timebase: every record, sent or read back, in time order, within the run.
    with can.LogReader(log_path) as reader:
        records = list(reader)
    tx = sorted(bytes(m.data) for m in records if not m.is_rx)
    assert tx == [bytes([k, 0, 0]) for k in range(stats.frames_tx)]
    stamps = [m.timestamp for m in records]
    assert stamps == sorted(stamps)
    assert stamps[-1] - stamps[0] <= stats.duration_ns / 1e9
