"""Nothing a bus delivers ends a WallRunner run; only a bus that is gone does.

A fake bus on a fake clock whose ``recv`` raises what python-can backends raise (udp_multicast's
``CanOperationError`` "could not unpack received message", an ``OSError``, a ``ValueError``,
``struct.error``) or returns error, remote and CAN FD frames between good ones: every good frame
reaches the node, the rest is counted by kind with one warning per kind, the run goes on. A bus
whose every receive fails ends the run with ``"bus gone"`` once :data:`vbus.wall.BUS_GONE_NS`
has passed, with the log closed and complete.
"""

from __future__ import annotations

import logging
import struct
from collections.abc import Callable
from pathlib import Path

import can
import msgpack
import pytest
from can.interfaces.udp_multicast.utils import unpack_message

from dbc.frame import Frame
from tests.vbus.clocked_bus import OFFSET_NS, ClockedBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.wall import BUS_GONE, BUS_GONE_NS, WallRunner, recv_error_kind

MS = 1_000_000

Event = Callable[[], can.Message | None]  # returns a frame or raises


def _undecodable() -> can.Message | None:
    # What udp_multicast raises for a datagram that is not a packed message.
    try:
        raise ValueError("unpack(b) received extra data.")
    except ValueError as cause:
        raise can.CanOperationError("could not unpack received message") from cause


def _socket_error() -> can.Message | None:
    try:
        raise OSError(100, "Network is down")
    except OSError as cause:
        raise can.CanOperationError("Failed to wait for IP/UDP socket: down") from cause


def _raise(exc: BaseException) -> Event:
    def event() -> can.Message | None:
        raise exc

    return event


class EventBus(ClockedBus):
    """A bus on a FakeClock: one scripted event per ``period_ns``, the first at ``period_ns``.

    ``recv(timeout)`` waits (moves the clock) until the next event is due or the timeout ends;
    a due event returns its frame or raises. After the script: ``tail`` (None: silence).
    """

    def __init__(
        self,
        clock: FakeClock,
        script: list[Event],
        *,
        period_ns: int = MS,
        tail: Event | None = None,
    ) -> None:
        super().__init__(clock, "events")
        self._script = list(script)
        self._period_ns = period_ns
        self._next_ns = period_ns
        self._tail = tail

    def recv(self, timeout: float | None = None) -> can.Message | None:
        now, target = self._clock.now_ns(), self._wait_end_ns(timeout)
        if not self._script and self._tail is not None:
            return self._tail()  # at once: a failing interface does not wait
        if not self._script or self._next_ns > target:
            self._clock.set(target)
            return None
        self._clock.set(max(now, self._next_ns))
        self._next_ns += self._period_ns
        msg = self._script.pop(0)()
        if msg is not None:  # stamped on arrival, on the realtime clock
            msg.timestamp = (OFFSET_NS + self._clock.now_ns()) / 1e9
        return msg


def _good(index: int) -> Event:
    def event() -> can.Message:
        return can.Message(
            arbitration_id=0x200, data=bytes([index]), is_extended_id=False, timestamp=0.0
        )

    return event


def _frame(**kwargs: object) -> Event:
    def event() -> can.Message:
        return can.Message(timestamp=0.0, **kwargs)  # type: ignore[arg-type]

    return event


HOSTILE: dict[str, list[Event]] = {
    "undecodable": [_undecodable, _raise(ValueError("bad dlc")), _raise(struct.error("short"))],
    "interface_error": [_socket_error, _raise(OSError(5, "I/O error")), _raise(can.CanError("x"))],
    "error_frame": [_frame(arbitration_id=0x20000004, is_error_frame=True, is_extended_id=True)],
    "remote_frame": [_frame(arbitration_id=0x0B0, is_remote_frame=True, is_extended_id=False)],
    "fd_frame": [_frame(arbitration_id=0x0B0, is_fd=True, data=bytes(64), is_extended_id=False)],
}


def test_hostile_input_between_good_frames_is_counted_by_kind_and_the_run_goes_on(
    caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    script: list[Event] = []
    index = 0
    for _round in range(3):  # each kind three times over: one warning per kind
        for events in HOSTILE.values():
            for event in events:
                script += [_good(index), event]
                index += 1
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    bus = EventBus(clock, script)
    log_path = tmp_path / "run.log"
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=len(script) * MS + 20 * MS)
    with caplog.at_level(logging.WARNING, logger="vbus.wall"):
        stats = runner.run()
    bus.shutdown()
    assert stats.stop_reason == "max duration"
    assert [f.data[0] for f, _ in node.received] == list(range(index))
    expected = {kind: 3 * len(events) for kind, events in HOSTILE.items()}
    assert dict(stats.rx_dropped) == expected
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == len(HOSTILE), warnings
    for kind in HOSTILE:
        assert sum(f"received {kind} " in w for w in warnings) == 1, (kind, warnings)
    assert "could not unpack received message" in " ".join(warnings)
    summary = stats.summary()
    assert "rx dropped {" in summary and "'undecodable': 9" in summary, summary
    # The node's ticks went on all along, and the log has every good frame and every tick.
    assert len(node.tick_times) == stats.ticks >= len(script) // 10
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert sum(m.arbitration_id == 0x200 for m in logged) == index


@pytest.mark.parametrize(
    ("exc", "kind"),
    [
        (ValueError("x"), "undecodable"),
        (struct.error("x"), "undecodable"),
        (TypeError("ord() expected a character"), "undecodable"),  # serial: a frame cut short
        (OSError(1, "x"), "interface_error"),
        (can.CanOperationError("x"), "interface_error"),
        (can.CanInitializationError("x"), "interface_error"),
    ],
)
def test_recv_error_kinds(exc: BaseException, kind: str) -> None:
    assert recv_error_kind(exc) == kind


def test_a_bus_that_is_gone_ends_the_run_with_the_reason_and_a_closed_log(tmp_path: Path) -> None:
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    good = [_good(i) for i in range(50)]
    bus = EventBus(clock, good, tail=_socket_error)  # 50 ms of frames, then every recv fails
    log_path = tmp_path / "run.blf"
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=60_000 * MS)
    stats = runner.run()
    bus.shutdown()
    assert stats.stop_reason == BUS_GONE
    assert "every receive failed for 2.0 s" in stats.stop_detail
    assert "Network is down" in stats.stop_detail
    # It ended once the failures had lasted BUS_GONE_NS, not before and not much after.
    assert 50 * MS + BUS_GONE_NS <= stats.duration_ns <= 50 * MS + BUS_GONE_NS + 10 * MS
    assert stats.summary().startswith(f"{BUS_GONE} (every receive failed")
    # The node went on ticking while the bus failed; the log is complete and closed.
    assert len(node.tick_times) >= BUS_GONE_NS // (10 * MS)
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert sum(m.arbitration_id == 0x200 for m in logged) == len(good)
    assert len(logged) == len(good) + stats.frames_tx


def test_failures_with_successes_between_them_are_never_a_gone_bus() -> None:
    # A junk datagram every 5 ms and nothing else for 6 s: every other receive succeeds (it
    # times out), so the bus is not gone however long the junk goes on.
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    bus = EventBus(clock, [_undecodable] * 1200, period_ns=5 * MS)
    stats = WallRunner(node, bus, clock, max_duration_ns=6_100 * MS).run()
    bus.shutdown()
    assert stats.stop_reason == "max duration"
    assert stats.rx_dropped["undecodable"] == 1200
    assert stats.ticks == 610


def test_bus_gone_time_is_a_parameter() -> None:
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    bus = EventBus(clock, [], tail=_socket_error)
    runner = WallRunner(PingNode(), bus, clock, bus_gone_ns=300 * MS, max_duration_ns=10_000 * MS)
    stats = runner.run()
    bus.shutdown()
    assert stats.stop_reason == BUS_GONE
    assert 300 * MS <= stats.duration_ns <= 310 * MS
    with pytest.raises(ValueError, match="bus_gone_ns"):
        WallRunner(PingNode(), bus, clock, bus_gone_ns=0)
    assert Frame(0x1, b"") == Frame(0x1, b"")  # (the node protocol's frame type is unchanged)


def _datagram(**fields: object) -> Event:
    """A message as python-can's udp_multicast receiver makes it of a peer's datagram: any
    msgpack map its ``Message(check=True)`` takes, which checks values, not their types (it
    raises for a datagram it refuses: the test would then fail)."""

    def event() -> can.Message:
        base: dict[str, object] = {"timestamp": 0.0, "arbitration_id": 0x0B0, "data": bytes(8)}
        return unpack_message(msgpack.packb({**base, **fields}), check=True)

    return event


#: Datagrams python-can accepts with an id or DLC no CAN frame has: dropped and counted before
#: the node or a log sees them (given to a log writer, one breaks it: "Unknown format code 'X'
#: for object of type 'float'", BLF: struct.error), and a remote one with a float id must not
#: end the run.
MALFORMED = {
    "float id": _datagram(arbitration_id=176.0),
    "fractional id": _datagram(arbitration_id=176.5),
    "NaN id": _datagram(arbitration_id=float("nan")),
    "remote, float id": _datagram(arbitration_id=176.5, is_remote_frame=True, data=b""),
    "float dlc": _datagram(dlc=8.0),
    "remote, float dlc": _datagram(dlc=8.0, is_remote_frame=True, data=b""),
}


@pytest.mark.parametrize("suffix", [".log", ".asc", ".blf"])
@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_a_datagram_with_fields_no_frame_has_is_dropped_not_fatal(
    tmp_path: Path, name: str, suffix: str
) -> None:
    script = [_good(0), MALFORMED[name], _good(1), MALFORMED[name], _good(2)]
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    bus = EventBus(clock, script)
    log_path = tmp_path / f"run{suffix}"
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=200 * MS)
    stats = runner.run()
    bus.shutdown()
    assert stats.stop_reason == "max duration"
    assert [f.data[0] for f, _ in node.received] == [0, 1, 2]  # nothing else reached the node
    assert dict(stats.rx_dropped) == {"malformed_frame": 2}
    assert stats.log_error == ""  # ...nor the log, which it would have broken
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert sum(m.arbitration_id == 0x200 for m in logged) == 3
    assert len(logged) == 3 + stats.frames_tx


class RefusingBus(EventBus):
    """An EventBus whose ``send`` raises ``refusals[i]`` on the i-th send (None: sent)."""

    def __init__(self, clock: FakeClock, refusals: list[BaseException | None]) -> None:
        super().__init__(clock, [])
        self._refusals = list(refusals)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        refusal = self._refusals.pop(0) if self._refusals else None
        if refusal is not None:
            raise refusal
        super().send(msg, timeout)


def _unpackable_timestamp() -> ValueError:
    # What python-can's serial backend raises for a frame stamped on the realtime clock (as
    # the runner's were): it packs the timestamp in ms as 32 bits (struct.pack("<I", ...)).
    try:
        struct.pack("<I", int(1.7e9 * 1000))
    except struct.error:
        return ValueError("Timestamp is out of range: 1700000000.0")
    raise AssertionError("packed")


SEND_REFUSALS: list[BaseException] = [
    can.CanOperationError("Transmit buffer full"),
    OSError(105, "No buffer space available"),
    _unpackable_timestamp(),
    struct.error("argument out of range"),
]


def test_a_bus_that_raises_on_send_is_counted_and_the_node_runs_on(
    caplog: pytest.LogCaptureFixture, tmp_path: Path
) -> None:
    # Any refusal of a send, an OSError as well as a CanError, is counted: none ends the run
    # (and so the ECU or plant process).
    refusals: list[BaseException | None] = []
    for refusal in SEND_REFUSALS:
        refusals += [refusal, None]
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    bus = RefusingBus(clock, refusals)
    ticks = 20
    runner = WallRunner(node, bus, clock, tmp_path / "run.log", max_duration_ns=ticks * 10 * MS)
    with caplog.at_level(logging.WARNING, logger="vbus.wall"):
        stats = runner.run()
    bus.shutdown()
    assert stats.stop_reason == "max duration"
    assert stats.ticks == ticks
    assert stats.tx_errors == len(SEND_REFUSALS)
    assert stats.frames_tx == len(bus.sent) == ticks - len(SEND_REFUSALS)
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert sum("send failed" in w for w in warnings) == 1, warnings
    # What was sent is logged, what was refused is not.
    with can.LogReader(tmp_path / "run.log") as reader:
        assert len(list(reader)) == len(bus.sent)
