"""EcuNode.settle(): the controller state of the next sample computed after the command.

Whether a runner calls it after each answer (WallRunner) or never (the simulated runner), the
node must send the same frames.
"""

from __future__ import annotations

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState

MS = 1_000_000
CODEC = Codec()


def _inputs(n: int) -> list[tuple[int, Frame]]:
    events = []
    for k in range(n):
        v = 25.0 - 0.01 * k
        slip = 0.05 + 0.1 * (k % 7) / 7  # enough slip for ABS to act, varying
        ws = CODEC.encode(
            "WHEEL_SPEED",
            {"WheelSpeed": v * (1 - slip) / 0.3, "VehicleSpeed": v,
             "WheelSpeedValid": 1, "VehicleSpeedValid": 1},
            k,
        )  # fmt: skip
        if k % 4 == 0:
            bd = CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 150.0, "PedalPressed": 1}, k // 4)
            events.append((k * 5 * MS, bd))
        events.append((k * 5 * MS + 100_000, ws))
    return events


def _run(settle: bool) -> tuple[list[Frame], EcuNode]:
    node = EcuNode(EcuConfig(wheel_speed_period_ns=5 * MS), codec=CODEC)
    out: list[Frame] = []
    for now, frame in _inputs(600):
        while node.next_deadline_ns() <= now:
            out += node.on_tick(node.next_deadline_ns())
        out += node.on_frame(frame, now)
        if settle:
            node.settle()
    return out, node


def test_commands_do_not_depend_on_who_settles() -> None:
    settled, node = _run(settle=True)
    lazy, _ = _run(settle=False)
    assert settled == lazy
    assert node.state is EcuState.ACTIVE
    assert len(settled) > 600


def test_settle_is_idempotent_and_cheap_when_nothing_is_pending() -> None:
    node = EcuNode(EcuConfig(wheel_speed_period_ns=5 * MS), codec=CODEC)
    node.settle()
    node.settle()
    assert node.state is EcuState.INIT
