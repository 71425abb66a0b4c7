"""The optional ``prepare(deadline)`` of a node: the plant's speculative integration and the
runner's idle-time call; and the echo filter sending a pre-marked message without a copy."""

from __future__ import annotations

import can

from dbc.codec import Codec
from dbc.frame import Frame
from plant.config import PlantConfig
from plant.node import PlantNode, TraceSample
from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.test_runner_fake_clock import ScriptedBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.busconfig import EchoFilterBus
from vbus.clock import FakeClock
from vbus.wall import PREPARE_MIN_NS, WallRunner

MS = 1_000_000


def _plant(trace: list[TraceSample] | None = None) -> PlantNode:
    config = PlantConfig(wheel_speed_period_ns=10 * MS, max_step_s=1e-3)
    return PlantNode(config, trace=None if trace is None else trace.append)


def _command(codec: Codec, counter: int, bar: float) -> Frame:
    return codec.encode(
        "BRAKE_PRESSURE_CMD", {"PressureCmd": bar, "AbsActive": 1, "PressureCmdInvalid": 0}, counter
    )


def test_a_prepared_tick_gives_the_same_frames_state_and_trace() -> None:
    codec = Codec()
    plain_trace: list[TraceSample] = []
    prepared_trace: list[TraceSample] = []
    plain, prepared = _plant(plain_trace), _plant(prepared_trace)
    for k in range(30):
        now = k * 10 * MS
        cmd = _command(codec, k, 20.0 + k)
        if k % 3:  # a command 3.7 ms into some periods, as the ECU's would arrive
            assert plain.on_frame(cmd, now - 6_300_000) == []
            assert prepared.on_frame(cmd, now - 6_300_000) == []
        prepared.prepare(now)
        assert prepared.time_ns < now or now == 0  # prepare left the node where it was
        assert prepared.on_tick(now) == plain.on_tick(now)
        assert prepared.state == plain.state
    assert prepared_trace == plain_trace


def test_a_frame_after_prepare_drops_it() -> None:
    codec = Codec()
    plain, prepared = _plant(), _plant()
    plain.on_tick(0)
    prepared.on_tick(0)
    prepared.prepare(10 * MS)
    for node in (plain, prepared):
        node.on_frame(_command(codec, 0, 50.0), 4 * MS)
        node.on_tick(10 * MS)
    assert prepared.state == plain.state
    assert prepared.commanded_pressure_bar == 50.0


def test_a_late_tick_continues_from_the_prepared_deadline() -> None:
    prepared = _plant()
    prepared.on_tick(0)
    prepared.prepare(10 * MS)
    prepared.on_tick(10 * MS + 30_000)
    assert prepared.time_ns == 10 * MS + 30_000
    assert prepared.state.t_s == (10 * MS + 30_000) / 1e9


class _Preparing(PingNode):
    def __init__(self) -> None:
        super().__init__(period_ns=10 * MS)
        self.prepared: list[int] = []

    def prepare(self, deadline_ns: int) -> None:
        self.prepared.append(deadline_ns)


def test_the_runner_prepares_each_deadline_once_with_time_to_spare() -> None:
    clock = FakeClock(start_ns=0, realtime_offset_ns=OFFSET_NS)
    node = _Preparing()
    msg = can.Message(arbitration_id=0x321, data=b"\x01", timestamp=(OFFSET_NS + 25 * MS) / 1e9)
    bus = ScriptedBus(clock, arrivals=[(25 * MS, msg)])
    runner = WallRunner(node, bus, clock, max_duration_ns=50 * MS)  # type: ignore[arg-type]
    try:
        runner.run()
    finally:
        bus.shutdown()
    assert node.tick_times == [0, 10 * MS, 20 * MS, 30 * MS, 40 * MS]
    # Once per deadline, and again for 30 ms after the frame at 25 ms (5 ms still left).
    assert node.prepared == [10 * MS, 20 * MS, 30 * MS, 30 * MS, 40 * MS]
    assert PREPARE_MIN_NS <= 5 * MS


class _Recorder(can.BusABC):
    def __init__(self) -> None:
        self.sent: list[can.Message] = []
        super().__init__(channel="rec")

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent.append(msg)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        return None, False


def test_echo_filter_sends_a_pre_marked_message_as_is_and_copies_others() -> None:
    bus = EchoFilterBus(_Recorder())
    try:
        marked = can.Message(arbitration_id=0x10, data=b"\x01", channel=bus.marker)
        plain = can.Message(arbitration_id=0x10, data=b"\x01")
        bus.send(marked)
        bus.send(plain)
        inner = bus._inner
        assert isinstance(inner, _Recorder)
        assert inner.sent[0] is marked
        assert inner.sent[1] is not plain and inner.sent[1].channel == bus.marker
        assert plain.channel is None
    finally:
        bus.shutdown()
