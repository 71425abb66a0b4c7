"""Fuzz the edge where python-can messages become the nodes' frames: classic data frames only.

The nodes see :class:`dbc.frame.Frame` only; remote, error and CAN FD frames, and payloads over
8 bytes, must stop at the edge (:func:`vbus.convert.is_classic_data`, which the wall runner
applies to every received message, and :func:`vbus.convert.from_message`). Random
``can.Message`` objects with every flag combination, extended ids, DLCs that disagree with the
payload, and the genuine payload of a consumed message dressed as a remote, error or FD frame.

The rule, stated independently here: a message is a classic data frame when it is not a remote,
error or CAN FD frame and carries at most 8 bytes. Its ``dlc`` field is not trusted (a
udp_multicast datagram sets it independently of the data): the frame carries the bytes
received, so a node's length check sees the real length.
"""

from __future__ import annotations

import random

import can
import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.node import EcuNode
from tests.helpers.fuzz_frames import ALL_LENGTHS, GenuineSender
from tests.helpers.rx_reference import brake_demand_rules, wheel_speed_rules
from tests.vbus.clocked_bus import OFFSET_NS
from vbus.clock import FakeClock
from vbus.convert import from_message, is_classic_data
from vbus.errors import FrameFormatError
from vbus.wall import WallRunner

CODEC = Codec()
MS = 1_000_000
EDGE_MESSAGES = 100_000
RUNNER_MESSAGES = 20_000


def classic(msg: can.Message) -> bool:
    """The module docstring's rule."""
    return not (msg.is_remote_frame or msg.is_error_frame or msg.is_fd) and len(msg.data) <= 8


def random_message(rng: random.Random, genuine: Frame | None = None) -> can.Message:
    """Every field drawn independently; ``genuine`` lends its id and payload (then the flags
    make it a remote, error or FD frame half of the time)."""
    extended = rng.random() < 0.5
    ident = rng.getrandbits(29 if extended else 11)
    data = rng.randbytes(rng.choice((*ALL_LENGTHS, 9, 10, 11)))
    if genuine is not None:
        ident, data, extended = genuine.arbitration_id, genuine.data, genuine.is_extended_id
    flags = rng.random() < (0.5 if genuine is not None else 0.6)
    remote = flags and rng.random() < 0.4
    error = flags and rng.random() < 0.4
    fd = flags and rng.random() < 0.5
    dlc = rng.randrange(16) if rng.random() < 0.2 else None  # None: len(data)
    return can.Message(
        arbitration_id=ident,
        is_extended_id=extended,
        is_remote_frame=remote,
        is_error_frame=error,
        is_fd=fd,
        bitrate_switch=fd and rng.random() < 0.5,
        data=data,
        dlc=dlc,
        check=False,
    )


def test_from_message_takes_classic_data_frames_only() -> None:
    rng = random.Random("edge")
    ws = GenuineSender(wheel_speed_rules())
    kinds = {True: 0, False: 0}
    for k in range(EDGE_MESSAGES):
        msg = random_message(rng, ws.send(rng) if k % 4 == 0 else None)
        ok = classic(msg)
        kinds[ok] += 1
        assert is_classic_data(msg) == ok, msg
        if ok:
            assert from_message(msg) == Frame(
                msg.arbitration_id, bytes(msg.data), msg.is_extended_id
            )
        else:
            with pytest.raises(FrameFormatError):
                from_message(msg)
    assert min(kinds.values()) > EDGE_MESSAGES // 4, kinds


class _QueueBus(can.BusABC):
    """A bus on a FakeClock that delivers queued (monotonic ns, message) at their times."""

    def __init__(self, clock: FakeClock, arrivals: list[tuple[int, can.Message]]) -> None:
        self._clock = clock
        self._arrivals = arrivals[::-1]  # popped from the end
        self.sent = 0
        super().__init__(channel="queue")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        assert timeout is not None
        target = self._clock.now_ns() + round(timeout * 1e9)
        if self._arrivals and self._arrivals[-1][0] <= target:
            at, msg = self._arrivals.pop()
            self._clock.set(max(at, self._clock.now_ns()))
            return msg
        self._clock.set(target)
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        self.sent += 1

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        raise AssertionError("recv is overridden")


class _Recording:
    """An EcuNode that also records what the runner delivers to it."""

    def __init__(self) -> None:
        self.ecu = EcuNode(codec=CODEC)
        self.delivered: list[Frame] = []

    def next_deadline_ns(self) -> int:
        return self.ecu.next_deadline_ns()

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        self.delivered.append(frame)
        return self.ecu.on_frame(frame, now_ns)

    def on_tick(self, now_ns: int) -> list[Frame]:
        return self.ecu.on_tick(now_ns)


def test_the_wall_runner_delivers_classic_data_frames_only() -> None:
    # Genuine WHEEL_SPEED and BRAKE_DEMAND every 10 and 20 ms keep the ECU working; between
    # them random messages, a quarter of them the latest genuine WHEEL_SPEED, half of those
    # dressed up as remote, error or FD frames (the other half reach the ECU as duplicates).
    rng = random.Random("edge-runner")
    ws, bd = GenuineSender(wheel_speed_rules()), GenuineSender(brake_demand_rules())
    start = 1 * MS
    arrivals: list[tuple[int, can.Message]] = []
    t = start
    for k in range(RUNNER_MESSAGES):
        t += 50_000
        if k % 200 == 0:
            msg = can.Message(
                arbitration_id=ws.rules.frame_id, data=ws.send(rng).data, is_extended_id=False
            )
        elif k % 400 == 100:
            msg = can.Message(
                arbitration_id=bd.rules.frame_id, data=bd.send(rng).data, is_extended_id=False
            )
        else:
            latest = ws.history[-1] if ws.history and k % 4 == 0 else None
            msg = random_message(rng, latest)
        msg.timestamp = (OFFSET_NS + t) / 1e9
        arrivals.append((t, msg))
    expected = [
        Frame(m.arbitration_id, bytes(m.data), m.is_extended_id) for _, m in arrivals if classic(m)
    ]
    clock = FakeClock(start_ns=start, realtime_offset_ns=OFFSET_NS)
    bus = _QueueBus(clock, arrivals)
    node = _Recording()
    runner = WallRunner(node, bus, clock, max_duration_ns=t + 10 * MS)  # type: ignore[arg-type]
    try:
        runner.run()
    finally:
        bus.shutdown()
    assert node.delivered == expected
    assert runner.stats.frames_rx == len(expected)
    assert runner.stats.rx_not_classic == RUNNER_MESSAGES - len(expected) > RUNNER_MESSAGES // 4
    # The genuine frames reached the ECU among the rest: it controlled (commands were sent).
    assert bus.sent > 0 and node.ecu.last_command is not None
    assert node.ecu.state.value in ("STANDBY", "ACTIVE")
