"""After a host stall the runner delivers the frames already waiting before an overdue tick.

A fake clock and a bus that already holds the frames: ``WHEEL_SPEED`` and ``BRAKE_DEMAND``
arrive on time every 10 ms (the DBC's periods), and the runner's process stalls for 45 ms. The
ECU's receive timeout is 4 periods (40 ms): ticked at the end of the stall before it is given
the frames that arrived during it, it would see both messages silent for 45 ms and enter FAULT
although not one frame was late. Two ways a stall ends are modelled: the process was frozen
while running (it wakes with nothing read) and while blocked in ``select`` (the wait returns the
first waiting frame, then the loop finds its deadlines overdue).
"""

from __future__ import annotations

import can
import pytest

import vbus.wall
from dbc.codec import Codec
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from tests.vbus.clocked_bus import OFFSET_NS, ClockedBus
from tests.vbus.wall_dummy_node import PingNode
from tools.nodes.ecu_monitor import EcuMonitor
from vbus.clock import FakeClock
from vbus.wall import DRAIN_MAX_FRAMES, WallRunner

MS = 1_000_000


class StallBus(ClockedBus):
    """A bus on a FakeClock holding ``arrivals`` (monotonic ns, message), in arrival order.

    The process stalls once, from ``stall_at_ns`` for ``stall_ns``: the first wait that reaches
    ``stall_at_ns`` with no frame arriving before it ends ``stall_ns`` later, returning nothing
    (``frozen="running"``) or the first frame that arrived meanwhile (``frozen="select"``).
    ``recv(0)`` returns a frame that has arrived by now.
    """

    def __init__(
        self,
        clock: FakeClock,
        arrivals: list[tuple[int, can.Message]],
        *,
        stall_at_ns: int | None = None,
        stall_ns: int = 0,
        frozen: str = "running",
    ) -> None:
        super().__init__(clock, "stall")
        self._arrivals = list(arrivals)
        self._stall_at_ns = stall_at_ns
        self._stall_ns = stall_ns
        self._frozen = frozen

    def recv(self, timeout: float | None = None) -> can.Message | None:
        now, target = self._clock.now_ns(), self._wait_end_ns(timeout)
        first = self._arrivals[0][0] if self._arrivals else None
        stall = self._stall_at_ns
        if stall is not None and target >= stall and (first is None or first > stall):
            self._stall_at_ns = None
            self._clock.set(max(now, stall) + self._stall_ns)
            if self._frozen == "select" and self._arrivals[0][0] <= self._clock.now_ns():
                return self._arrivals.pop(0)[1]
            return None
        if first is not None and first <= target:
            at, msg = self._arrivals.pop(0)
            self._clock.set(max(at, now))
            return msg
        self._clock.set(target)
        return None


def _message(frame_id: int, data: bytes, at_ns: int) -> can.Message:
    return can.Message(
        arbitration_id=frame_id,
        data=data,
        is_extended_id=False,
        timestamp=(OFFSET_NS + at_ns) / 1e9,
    )


def plant_traffic(codec: Codec, duration_ns: int) -> list[tuple[int, can.Message]]:
    """WHEEL_SPEED and BRAKE_DEMAND every 10 ms, 5 ms apart, a car at 20 m/s braking gently
    (the ECU in STANDBY: inputs valid, no slip control), each received when it was stamped."""
    out: list[tuple[int, can.Message]] = []
    counters = {"WHEEL_SPEED": 0, "BRAKE_DEMAND": 0}
    for k in range(duration_ns // (10 * MS)):
        for name, phase_ns, signals in (
            (
                "WHEEL_SPEED",
                1 * MS,
                {
                    "WheelSpeed": 20.0 / 0.3,
                    "VehicleSpeed": 20.0,
                    "WheelSpeedValid": 1,
                    "VehicleSpeedValid": 1,
                },
            ),
            ("BRAKE_DEMAND", 6 * MS, {"DriverPressure": 0.0, "PedalPressed": 0}),
        ):
            at = k * 10 * MS + phase_ns
            frame = codec.encode(name, signals, counters[name] % 15)
            counters[name] += 1
            out.append((at, _message(frame.arbitration_id, frame.data, at)))
    return out


def _run_ecu(frozen: str, stall_at_ns: int) -> tuple[EcuMonitor, WallRunner, int]:
    codec = Codec()
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    traffic = plant_traffic(codec, 300 * MS)
    bus = StallBus(clock, traffic, stall_at_ns=stall_at_ns, stall_ns=45 * MS, frozen=frozen)
    monitor = EcuMonitor(EcuNode(EcuConfig(), codec=codec), codec, echo=False)
    runner = WallRunner(monitor, bus, clock, max_duration_ns=300 * MS, poll_window_ns=0)
    try:
        runner.run()
    finally:
        bus.shutdown()
    return monitor, runner, len(traffic)


@pytest.mark.parametrize("frozen", ["running", "select"])
@pytest.mark.parametrize("stall_at_ms", [101.5, 106.5, 108.0])
def test_a_45_ms_stall_with_frames_on_time_is_no_fault(frozen: str, stall_at_ms: float) -> None:
    monitor, runner, sent = _run_ecu(frozen, round(stall_at_ms * MS))
    if frozen == "running":
        # The stall made a deadline overdue, with ~4 periods of both messages waiting. (Woken
        # from select, the frame it returns may push the deadline past the end of the stall.)
        assert runner.stats.drained_frames >= 6
    assert runner.stats.frames_rx == sent
    assert monitor.fault_entries == 0, monitor.transitions
    assert monitor.node.state is EcuState.STANDBY


def test_without_the_drain_the_same_stall_is_a_false_fault(monkeypatch: pytest.MonkeyPatch) -> None:
    # The control: the scenario is sharp (the old order, tick first, faults the ECU).
    monkeypatch.setattr(vbus.wall, "DRAIN_LATE_NS", 1 << 62)
    monitor, _runner, _ = _run_ecu("running", round(101.5 * MS))
    assert monitor.fault_entries == 1, monitor.transitions


def test_waiting_frames_come_first_in_stamp_order_and_a_later_one_after_the_tick() -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    # Waiting after a stall from 12 to 62 ms, read in this (not stamp) order: the frames
    # stamped 30, 20 and 40 ms (an adapter's own stamps); then one stamped after the stall.
    arrivals = [
        (30 * MS, _message(0x301, b"\x03", 30 * MS)),
        (31 * MS, _message(0x302, b"\x02", 20 * MS)),
        (40 * MS, _message(0x303, b"\x04", 40 * MS)),
        (70 * MS, _message(0x304, b"\x07", 70 * MS)),
    ]
    node = PingNode(period_ns=50 * MS)
    bus = StallBus(clock, arrivals, stall_at_ns=12 * MS, stall_ns=50 * MS)
    events: list[tuple[str, int]] = []  # (event, node time rounded to the µs: float stamps)
    tick, frame = node.on_tick, node.on_frame
    node.on_tick = lambda now: (events.append(("tick", round(now, -3))), tick(now))[1]  # type: ignore[method-assign]
    node.on_frame = lambda f, now: (
        events.append((f"rx{f.data[0]}", round(now, -3))),
        frame(f, now),
    )[1]  # type: ignore[method-assign]
    runner = WallRunner(node, bus, clock, max_duration_ns=100 * MS, poll_window_ns=0)
    runner.run()
    bus.shutdown()
    # The tick due at 50 ms runs at 62 ms, after the three frames stamped before then, given
    # in stamp order with their stamps; the one of 70 ms comes when it arrives.
    assert events[:5] == [
        ("tick", 0),
        ("rx2", 20 * MS),
        ("rx3", 30 * MS),
        ("rx4", 40 * MS),
        ("tick", 62 * MS),
    ], events
    assert events[5] == ("rx7", 70 * MS)
    assert runner.stats.drained_frames == 3


def test_the_drain_is_bounded_under_a_flood() -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    flood = [
        (20 * MS + i * 1_000, _message(0x400, b"\x00", 20 * MS + i * 1_000)) for i in range(5000)
    ]
    node = PingNode(period_ns=30 * MS)
    bus = StallBus(clock, flood, stall_at_ns=12 * MS, stall_ns=88 * MS)  # wakes at 100 ms
    frames_before_tick: list[int] = []
    tick = node.on_tick
    node.on_tick = lambda now: (frames_before_tick.append(len(node.received)), tick(now))[1]  # type: ignore[method-assign]
    runner = WallRunner(node, bus, clock, max_duration_ns=120 * MS, poll_window_ns=0)
    runner.run()
    bus.shutdown()
    # The tick overdue at 100 ms came after DRAIN_MAX_FRAMES of the 5000 waiting frames.
    assert node.tick_times[1] == 100 * MS
    assert frames_before_tick[1] == DRAIN_MAX_FRAMES == runner.stats.drained_frames
    assert len(node.received) == len(flood)  # the rest after it
