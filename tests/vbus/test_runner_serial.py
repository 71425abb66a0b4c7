"""WallRunner on python-can's ``serial`` interface, over pyserial's ``loop://`` port.

The serial interface packs a message's timestamp as milliseconds in 32 bits: a frame stamped
on the realtime clock (1.7e12 ms) cannot be packed and its send raises. The runner hands the
bus messages stamped 0.0 (python-can's default) and keeps the true time in its log; a frame
received with that 0.0 (the sender's, passed on by the serial interface) is given the time it
was read.
"""

from __future__ import annotations

import logging
import os
import struct
import threading
import tty
from pathlib import Path

import can
import pytest
import serial

from dbc.frame import Frame
from tests.vbus.wall_dummy_node import PingNode
from vbus.busconfig import ScreenedSerialBus, open_bus, resolve_bus_settings
from vbus.clock import MonotonicClock
from vbus.wall import WallRunner, recv_error_kind

MS = 1_000_000
FRAMES = 5


def test_the_runner_sends_on_the_serial_interface_and_logs_the_true_time(tmp_path: Path) -> None:
    # The serial interface takes the runner's frames (no "Timestamp is out of range" send
    # error): they reach the port, come back through loop://, and the log has their true time.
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
    # They get the time they were read; none re-anchors the realtime offset (node time would
    # stand still at the first one's instant).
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


class _SendsOnceAt:
    """Sends one frame at ``at_ns`` and records what it receives."""

    def __init__(self, at_ns: int) -> None:
        self.at_ns: int | None = at_ns
        self.received: list[Frame] = []

    def next_deadline_ns(self) -> int | None:
        return self.at_ns

    def on_tick(self, now_ns: int) -> list[Frame]:
        self.at_ns = None
        return [Frame(0x100, b"\x01\x02", False)]

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        self.received.append(frame)
        return []


def test_a_frame_cut_short_on_the_serial_line_is_dropped_and_the_run_goes_on() -> None:
    # Start byte, stamp, DLC, id and data, then silence: no end byte. python-can's serial
    # receiver does ord() of the read that timed out, a TypeError; before, it ended the run
    # (and brake-ecu / brake-plant with it).
    settings = resolve_bus_settings("serial", "loop://", environ={}, config_files=[])
    bus = open_bus(settings)
    cut = b"\xaa" + struct.pack("<I", 5) + b"\x08" + struct.pack("<I", 0x123) + bytes(8)
    bus._ser.write(cut)  # what the peer sent before it stopped
    node = _SendsOnceAt(400 * MS)
    runner = WallRunner(node, bus, MonotonicClock(), max_duration_ns=1_500 * MS)
    try:
        stats = runner.run()
    finally:
        bus.shutdown()
    assert stats.stop_reason == "max duration", stats.summary()
    assert dict(stats.rx_dropped) == {"undecodable": 1}
    # The line is read on: the frame sent after the cut one comes back.
    assert [(f.arbitration_id, f.data) for f in node.received] == [(0x100, b"\x01\x02")]


class _Listener:
    """Records what it receives, never ticks."""

    def __init__(self) -> None:
        self.received: list[tuple[Frame, int]] = []

    def next_deadline_ns(self) -> int | None:
        return None

    def on_tick(self, now_ns: int) -> list[Frame]:
        return []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        self.received.append((frame, now_ns))
        return []


def test_stamps_jumping_between_timebases_are_counted_with_one_warning(
    caplog: pytest.LogCaptureFixture,
) -> None:
    # A serial peer's stamps are its own: here they alternate between two timebases 100 s
    # apart, so every frame re-anchors: counted, and warned once, not once per frame.
    settings = resolve_bus_settings("serial", "loop://", environ={}, config_files=[])
    bus = open_bus(settings)
    frames = 200
    for k in range(frames):
        stamp_ms = 1_000 + (100_000 if k % 2 else 0) + k
        head = b"\xaa" + struct.pack("<I", stamp_ms) + b"\x02" + struct.pack("<I", 0x123)
        bus._ser.write(head + bytes([k % 256, 0]) + b"\xbb")
    node = _Listener()
    runner = WallRunner(node, bus, MonotonicClock(), max_duration_ns=500 * MS)
    try:
        with caplog.at_level(logging.WARNING, logger="vbus.wall"):
            stats = runner.run()
    finally:
        bus.shutdown()
    assert [f.data[0] for f, _ in node.received] == [k % 256 for k in range(frames)]
    times = [t for _, t in node.received]
    assert times == sorted(times)  # node time never went back
    assert stats.rx_reanchored == frames
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "re-anchored" in warnings[0], warnings


def test_a_peer_sending_only_garbled_frames_never_makes_the_bus_gone() -> None:
    # Frames whose end byte is wrong, back to back: python-can raises CanOperationError for
    # each, without a cause. They are bytes that arrived, not a failing interface: counted,
    # and the run is not ended as "bus gone" after bus_gone_ns.
    settings = resolve_bus_settings("serial", "loop://", environ={}, config_files=[])
    bus = open_bus(settings)
    head = b"\xaa" + struct.pack("<I", 5) + b"\x02" + struct.pack("<I", 0x123)
    garbled = head + b"\x01\x02" + b"\x00"  # end byte 0x00, not 0xBB
    done = threading.Event()

    def peer() -> None:
        while not done.is_set():
            bus._ser.write(garbled * 10)
            done.wait(0.005)

    thread = threading.Thread(target=peer)
    node = _Listener()
    runner = WallRunner(
        node, bus, MonotonicClock(), max_duration_ns=1_000 * MS, bus_gone_ns=200 * MS
    )
    thread.start()
    try:
        stats = runner.run()
    finally:
        done.set()
        thread.join()
        bus.shutdown()
    assert stats.stop_reason == "max duration", stats.summary()
    assert set(stats.rx_dropped) == {"undecodable"} and stats.rx_dropped["undecodable"] > 10
    assert node.received == []


class _FailingPort:
    """A serial port that has gone: every read raises pyserial's SerialException."""

    def read(self, size: int = 1) -> bytes:
        raise serial.SerialException("device reports readiness to read but returned no data")


def test_an_error_of_the_port_itself_stays_an_interface_error() -> None:
    bus = ScreenedSerialBus.__new__(ScreenedSerialBus)  # no port opened: not __init__
    bus._ser = _FailingPort()
    bus._is_shutdown = True  # nothing to shut down
    with pytest.raises(can.CanOperationError) as info:
        bus._recv_internal(0.0)
    assert recv_error_kind(info.value) == "interface_error"  # counts towards a gone bus


def _serial_frame(arbitration_id: int, data: bytes) -> bytes:
    """A frame as python-can's serial interface writes it."""
    return (
        b"\xaa"
        + struct.pack("<I", 7)
        + bytes([len(data)])
        + struct.pack("<I", arbitration_id)
        + data
        + b"\xbb"
    )


def test_a_receive_on_a_serial_device_waits_the_callers_timeout_not_the_ports() -> None:
    """On a device with a descriptor (a pty here, as a real port), an empty receive returns at
    once for timeout 0: python-can's read, which waits the port's 0.1 s whatever the caller
    asked, is not reached (before, every empty poll of a 10 ms runner blocked 0.1 s). A frame
    that is there is read whole."""
    master, slave = os.openpty()
    bus = ScreenedSerialBus(os.ttyname(slave))
    try:
        tty.setraw(slave)
        reads: list[int] = []
        real_read = bus._ser.read

        def counted_read(size: int = 1) -> bytes:
            reads.append(size)
            return real_read(size)

        bus._ser.read = counted_read
        assert bus.recv(timeout=0.0) is None
        assert reads == []  # nothing there: the port's timeout was not waited
        os.write(master, _serial_frame(0x123, b"\x01\x02"))
        msg = bus.recv(timeout=1.0)
        assert msg is not None and msg.arbitration_id == 0x123 and bytes(msg.data) == b"\x01\x02"
    finally:
        bus.shutdown()
        os.close(master)
        os.close(slave)
