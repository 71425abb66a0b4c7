"""EcuNode.expected_frame_ns(): when the next triggering WHEEL_SPEED is expected (a hint for
the wall-clock runner's poll window; it changes nothing in the node)."""

from __future__ import annotations

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState

MS = 1_000_000
CODEC = Codec()
PERIOD_NS = 5 * MS


def _ws(counter: int, valid: int = 1) -> Frame:
    return CODEC.encode(
        "WHEEL_SPEED",
        {"WheelSpeed": 60.0, "VehicleSpeed": 20.0, "WheelSpeedValid": valid,
         "VehicleSpeedValid": 1},
        counter,
    )  # fmt: skip


def _bd(counter: int) -> Frame:
    return CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 80.0, "PedalPressed": 1}, counter)


def _node(**kwargs: object) -> EcuNode:
    return EcuNode(EcuConfig(wheel_speed_period_ns=PERIOD_NS, **kwargs), codec=CODEC)  # type: ignore[arg-type]


def _tick_until(node: EcuNode, now_ns: int) -> None:
    while node.next_deadline_ns() <= now_ns:
        node.on_tick(node.next_deadline_ns())


def test_none_before_the_first_wheel_speed() -> None:
    node = _node()
    assert node.expected_frame_ns() is None
    node.on_frame(_bd(0), 1 * MS)  # BRAKE_DEMAND does not trigger a step
    assert node.expected_frame_ns() is None
    node.on_tick(0)
    assert node.expected_frame_ns() is None


def test_last_valid_arrival_plus_the_period() -> None:
    node = _node()
    node.on_frame(_bd(0), 0)
    for k in range(10):
        arrival = k * PERIOD_NS + 37_000 * (k % 3)  # jittered arrivals
        node.on_frame(_ws(k), arrival)
        assert node.expected_frame_ns() == arrival + PERIOD_NS
    assert node.state is not EcuState.INIT
    last = node.expected_frame_ns()
    node.on_frame(_bd(1), 46 * MS)  # another consumed message: no change
    assert node.expected_frame_ns() == last
    node.on_frame(_ws(10, valid=0), 47 * MS)  # a rejected WHEEL_SPEED: no change
    assert node.expected_frame_ns() == last


def test_none_while_timed_out_and_back_after_recovery() -> None:
    node = _node()
    node.on_frame(_bd(0), 0)
    node.on_frame(_ws(0), 1 * MS)
    assert node.expected_frame_ns() == 1 * MS + PERIOD_NS
    timeout = 1 * MS + 4 * PERIOD_NS  # timeout_factor 4
    _tick_until(node, timeout)
    assert node.state is EcuState.FAULT
    assert node.expected_frame_ns() is None
    recovery = EcuConfig().recovery_frames
    t = timeout
    for k in range(1, recovery + 1):
        t += PERIOD_NS
        node.on_frame(_bd(k), t)
        node.on_frame(_ws(k), t + 100_000)
        expected = node.expected_frame_ns()
        assert (expected is None) == (k < recovery)  # still failed until recovered
    assert node.expected_frame_ns() == t + 100_000 + PERIOD_NS


def test_none_in_time_mode() -> None:
    node = _node(trigger="time")
    node.on_frame(_bd(0), 0)
    node.on_frame(_ws(0), 1 * MS)
    assert node.expected_frame_ns() is None
