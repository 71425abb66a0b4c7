"""A step of the realtime clock (NTP, an operator) while a node runs on a real bus.

python-can stamps received frames on ``CLOCK_REALTIME``; the runner maps them to node time with
the offset to the monotonic clock it measured at start. When the realtime clock steps, every
later stamp is off by the step. Stepped back, the stamps fell behind the last time given to the
node and were clamped to it: every frame for the length of the step (up to the 5 s re-anchor
threshold) reached the node at one frozen instant while its ticks went on, so an ECU saw its
inputs time out and went to FAULT with every frame on time. A frame stamped out of the window
the runner expects makes it measure the offset again: a changed offset is a step, re-anchored
at once.
"""

from __future__ import annotations

import can
import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.test_runner_stall import StallBus, plant_traffic
from tools.nodes.ecu_monitor import EcuMonitor
from vbus.clock import FakeClock
from vbus.wall import WallRunner

MS = 1_000_000
STEP_AT_NS = 500 * MS


class SteppingBus(StallBus):
    """The plant's traffic, stamped on a realtime clock that steps by ``step_ns`` at
    :data:`STEP_AT_NS` (the fake clock's offset with it)."""

    def __init__(
        self, clock: FakeClock, traffic: list[tuple[int, can.Message]], step_ns: int
    ) -> None:
        for at, msg in traffic:
            if at >= STEP_AT_NS:
                msg.timestamp += step_ns / 1e9
        super().__init__(clock, traffic)
        self._step_ns = step_ns
        self._stepped = False

    def recv(self, timeout: float | None = None) -> can.Message | None:
        msg = super().recv(timeout)
        if not self._stepped and self._clock.now_ns() >= STEP_AT_NS:
            self._stepped = True
            self._clock.step_realtime(self._step_ns)
        return msg


class Recording(EcuMonitor):
    """The ECU process's monitor, noting the node time of every frame it is given."""

    def __init__(self, node: EcuNode, codec: Codec, *, echo: bool) -> None:
        super().__init__(node, codec, echo=echo)
        self.times: list[int] = []

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        self.times.append(now_ns)
        return super().on_frame(frame, now_ns)


@pytest.mark.parametrize("step_ms", [-300, -50, 50, 300])
def test_a_realtime_step_is_re_anchored_and_the_ecu_never_faults(step_ms: int) -> None:
    codec = Codec()
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    traffic = plant_traffic(codec, 1_000 * MS)
    arrivals = [at for at, _ in traffic]
    bus = SteppingBus(clock, traffic, step_ms * MS)
    monitor = Recording(EcuNode(EcuConfig(), codec=codec), codec, echo=False)
    times = monitor.times
    runner = WallRunner(monitor, bus, clock, max_duration_ns=1_000 * MS, poll_window_ns=0)
    try:
        runner.run()
    finally:
        bus.shutdown()
    assert monitor.fault_entries == 0, monitor.transitions
    assert monitor.node.state is EcuState.STANDBY
    # Every frame at the time it arrived (the fake bus stamps a frame when it arrives).
    assert len(times) == len(arrivals)
    assert max(abs(t - at) for t, at in zip(times, arrivals, strict=True)) < 1 * MS
    assert runner.stats.rx_reanchored == 1
