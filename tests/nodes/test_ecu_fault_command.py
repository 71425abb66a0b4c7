"""ECU node in FAULT: BRAKE_PRESSURE_CMD at its DBC cycle time, AbsActive 0, carrying the
driver's pressure while BRAKE_DEMAND is valid and no pressure claim (PressureCmd 0,
PressureCmdInvalid 1) once it has failed.

Exact schedules on a synthetic clock: the ECU must hand back to the driver itself, whatever
the hydraulic unit does when commands stop (a third-party unit may have no command timeout).
"""

from __future__ import annotations

from collections.abc import Mapping
from importlib import resources

import cantools.database
import pytest

from dbc.codec import Codec
from dbc.database import DBC_RESOURCE
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.errors import ParameterError
from ecu.node import EcuNode
from ecu.status import EcuState
from tests.nodes.nodekit import CODEC, MS, Recorder, brake_demand, wheel_speed

Inputs = list[tuple[int, Frame]]


def period_ns(message: str) -> int:
    period = CODEC.period_ns(message)
    assert period is not None
    return period


WS_PERIOD = period_ns("WHEEL_SPEED")
BD_PERIOD = period_ns("BRAKE_DEMAND")
CMD_PERIOD = period_ns("BRAKE_PRESSURE_CMD")
TIMEOUT = EcuConfig().timeout_factor * WS_PERIOD


def run(
    node: EcuNode, inputs: Inputs, until_ns: int
) -> list[tuple[int, str, Mapping[str, object]]]:
    """Feed timed frames and tick at every deadline (frames first at equal times, as vbus.sim)."""
    out: list[tuple[int, str, Mapping[str, object]]] = []
    pending = sorted(inputs, key=lambda item: item[0])
    i = 0

    def record(t: int, frames: list[Frame]) -> None:
        for frame in frames:
            decoded = CODEC.decode(frame)
            out.append((t, decoded.name, decoded.signals))

    while True:
        deadline = node.next_deadline_ns()
        t_in = pending[i][0] if i < len(pending) else None
        if t_in is not None and t_in <= deadline and t_in <= until_ns:
            record(t_in, node.on_frame(pending[i][1], t_in))
            i += 1
        elif deadline <= until_ns:
            record(deadline, node.on_tick(deadline))
        else:
            return out


def commands(out: list[tuple[int, str, Mapping[str, object]]]) -> list[tuple[int, object, object]]:
    return [
        (t, s["PressureCmd"], s["AbsActive"]) for t, name, s in out if name == "BRAKE_PRESSURE_CMD"
    ]


def inputs_until(ws_last_ns: int, bd_until_ns: int, pressure: dict[int, float]) -> Inputs:
    """WHEEL_SPEED every period up to `ws_last_ns`, BRAKE_DEMAND on to `bd_until_ns`.

    `pressure` maps a time to the driver pressure sent from then on.
    """
    frames: Inputs = [(k * WS_PERIOD, wheel_speed(k)) for k in range(ws_last_ns // WS_PERIOD + 1)]
    for k in range(bd_until_ns // BD_PERIOD + 1):
        t = k * BD_PERIOD
        frames.append((t, brake_demand(k, pressure[max(at for at in pressure if at <= t)])))
    return frames


def test_wheel_speed_stops_fault_at_timeout_then_commands_at_cycle_time() -> None:
    node = EcuNode(EcuConfig(controller="fbl"), controller=Recorder(active=True))
    ws_last = 50 * MS
    change = 120 * MS  # the driver eases off during the FAULT: the command follows
    until = 300 * MS
    out = run(node, inputs_until(ws_last, until, {0: 150.0, change: 90.0}), until)
    fault_at = ws_last + TIMEOUT
    # The control loop's commands, one per WHEEL_SPEED, ABS engaged (the recorder's 42 bar).
    loop = [(k * WS_PERIOD, 42.0, 1) for k in range(1, ws_last // WS_PERIOD + 1)]
    # FAULT exactly at the timeout: the driver's pressure at once, then every cycle time.
    fault = [(t, 150.0 if t < change else 90.0, 0) for t in range(fault_at, until + 1, CMD_PERIOD)]
    assert commands(out) == loop + fault
    assert node.state is EcuState.FAULT
    statuses = [s["EcuState"] for t, name, s in out if name == "ECU_STATUS"]
    assert statuses == ["STANDBY", "FAULT", "FAULT", "FAULT"]  # t = 0, 100, 200, 300 ms


def test_fault_starts_at_the_timeout_not_one_ns_before() -> None:
    node = EcuNode(EcuConfig(controller="fbl"), controller=Recorder())
    inputs = inputs_until(0, 0, {0: 150.0})
    assert commands(run(node, inputs, TIMEOUT - 1)) == []
    assert node.state is EcuState.STANDBY and node.next_deadline_ns() == TIMEOUT
    assert node.on_tick(TIMEOUT - 1) == []
    (frame,) = node.on_tick(TIMEOUT)
    # WHEEL_SPEED timed out, BRAKE_DEMAND (period 20 ms) has not: the demand is still current.
    assert CODEC.decode(frame).signals == {
        "PressureCmd": 150.0,
        "AbsActive": 0,
        "PressureCmdInvalid": 0,
    }
    assert node.state.name == "FAULT"
    assert node.next_deadline_ns() == TIMEOUT + CMD_PERIOD


def test_a_late_tick_sends_one_command_and_returns_to_the_schedule() -> None:
    node = EcuNode(EcuConfig(controller="fbl"), controller=Recorder())
    run(node, inputs_until(0, 0, {0: 150.0}), TIMEOUT)
    assert node.state is EcuState.FAULT
    late = TIMEOUT + 3 * CMD_PERIOD + CMD_PERIOD // 2
    sent = [CODEC.decode(f).name for f in node.on_tick(late)]
    assert sent.count("BRAKE_PRESSURE_CMD") == 1
    assert node.next_deadline_ns() == TIMEOUT + 4 * CMD_PERIOD


def test_control_step_commands_in_fault_are_not_doubled() -> None:
    """BRAKE_DEMAND times out while WHEEL_SPEED goes on: one command per step, none extra."""
    node = EcuNode(EcuConfig(controller="fbl"), controller=Recorder(active=True))
    until = 200 * MS
    out = run(node, inputs_until(until, 0, {0: 120.0}), until)
    fault_at = period_ns("BRAKE_DEMAND") * EcuConfig().timeout_factor
    assert fault_at % WS_PERIOD == 0  # the timeout falls on a WHEEL_SPEED instant
    got = [c for c in commands(out) if c[0] >= fault_at]
    # The frame at fault_at finds the timeout first: from there every step is a FAULT command,
    # each restarting the cycle, so no periodic one is due in between. BRAKE_DEMAND has failed:
    # the ECU no longer claims the driver's last 120 bar (PressureCmd 0, PressureCmdInvalid 1).
    assert got == [(t, 0.0, 0) for t in range(fault_at, until + 1, WS_PERIOD)]
    invalid = [s["PressureCmdInvalid"] for t, n, s in out if n == "BRAKE_PRESSURE_CMD"]
    assert all(v == 0 for v in invalid[: -len(got)]) and all(v == 1 for v in invalid[-len(got) :])
    assert node.last_pressure_valid is False
    assert commands(out)[0] == (WS_PERIOD, 42.0, 1)


def test_time_trigger_fault_commands_fill_between_steps() -> None:
    period = 2 * CMD_PERIOD
    node = EcuNode(
        EcuConfig(controller="fbl", trigger="time", period_ns=period), controller=Recorder()
    )
    ws_last = 40 * MS
    until = 200 * MS
    out = run(node, inputs_until(ws_last, until, {0: 100.0}), until)
    fault_at = ws_last + TIMEOUT
    got = [c[0] for c in commands(out) if c[0] >= fault_at]
    assert got == list(range(fault_at, until + 1, CMD_PERIOD))
    assert {c[1:] for c in commands(out) if c[0] >= fault_at} == {(100.0, 0)}


def test_missing_pressure_maximum_is_an_error_at_construction() -> None:
    """No DBC maximum must not clamp every command to 0 bar: a clear error instead."""
    text = resources.files("dbc").joinpath(DBC_RESOURCE).read_text(encoding="utf-8")
    database = cantools.database.load_string(text, database_format="dbc", strict=True)
    assert isinstance(database, cantools.database.can.Database)
    message = database.get_message_by_name("BRAKE_PRESSURE_CMD")
    message.get_signal_by_name("PressureCmd").maximum = None  # a private copy of the DBC
    with pytest.raises(ParameterError, match="PressureCmd needs a positive DBC maximum"):
        EcuNode(EcuConfig(controller="fbl"), codec=Codec(database))
