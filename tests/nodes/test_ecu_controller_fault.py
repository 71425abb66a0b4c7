"""The ECU never dies of its own arithmetic: a control step that raises or gives a command
that is not a number is a controller fault, counted, handed back to the driver as a FAULT.

Synthetic frames on a simulated clock, no bus. A model whose formulas overflow
(``wheel_radius_m=1e300``: ``r**2`` raises OverflowError at every control step) is refused at
construction; it is rebuilt here behind the checks to show the run-time guard.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, ClassVar

import pytest

from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.control import Command, Measurement, make_controller
from ecu.errors import ParameterError
from ecu.node import EcuNode
from ecu.speed_estimator import SpeedEstimate, SpeedEstimator
from ecu.status import EcuState
from tests.nodes.nodekit import CODEC, MS, brake_demand, wheel_speed

DRIVER_BAR = 150.0
RECOVERY = EcuConfig().recovery_frames


@dataclass
class Failing:
    """A controller commanding 42 bar with ABS engaged, except at the steps in ``fail_at``
    (0-based, counted over every call of ``step``), where it does what ``failure`` says."""

    failure: str
    fail_at: frozenset[int] = frozenset({3})
    calls: list[Measurement] = field(default_factory=list)

    def initial_state(self) -> int:
        return 0

    def step(self, state: int, measurement: Measurement, dt_s: float) -> tuple[int, Command]:
        index = len(self.calls)
        self.calls.append(measurement)
        pressure, slip = 42.0, 0.1
        if index in self.fail_at:
            if self.failure == "overflow":
                math.exp(1e6)  # OverflowError: math range error
            elif self.failure == "zero_division":
                pressure = 1.0 / (dt_s - dt_s)
            elif self.failure == "math_domain":
                pressure = math.sqrt(-dt_s)  # ValueError: math domain error
            else:
                pressure = float(self.failure)  # "nan", "inf", "-inf"
        return state + 1, Command(pressure, 10.0 * pressure, True, slip)


def drive(node: EcuNode, frames: int, start: int = 0) -> list[tuple[int, dict[str, object]]]:
    """``frames`` WHEEL_SPEED periods of 10 ms (BRAKE_DEMAND every other one, first), the node
    ticked at its deadlines; what it sent, decoded, with the WHEEL_SPEED index."""
    out: list[tuple[int, dict[str, object]]] = []

    def record(k: int, sent: list[Frame]) -> None:
        for frame in sent:
            decoded = CODEC.decode(frame)
            out.append((k, {"name": decoded.name, **decoded.signals}))

    for k in range(start, start + frames):
        now = k * 10 * MS
        while node.next_deadline_ns() < now:
            record(k, node.on_tick(node.next_deadline_ns()))
        if k % 2 == 0:
            record(k, node.on_frame(brake_demand((k // 2) % 15, DRIVER_BAR), now))
        record(k, node.on_frame(wheel_speed(k % 15), now))
    return out


def commands(out: list[tuple[int, dict[str, object]]]) -> dict[int, tuple[object, ...]]:
    """Per WHEEL_SPEED index: (PressureCmd, AbsActive, PressureCmdInvalid) of its command."""
    return {
        k: (s["PressureCmd"], s["AbsActive"], s["PressureCmdInvalid"])
        for k, s in out
        if s["name"] == "BRAKE_PRESSURE_CMD"
    }


def test_an_overflowing_model_is_refused_at_construction() -> None:
    # Finite and > 0, yet r**2 overflows.
    with pytest.raises(ParameterError, match="wheel_radius_m must lie in"):
        EcuNode(EcuConfig(controller_options={"wheel_radius_m": 1e300}))


def test_an_overflowing_model_is_a_counted_fault_not_a_crash() -> None:
    # The same control law with r = 1e300 built behind the model's checks: r**2 raises
    # OverflowError at every step. The ECU hands back to the driver and keeps running.
    controller = make_controller("fblpid")
    object.__setattr__(controller.model, "wheel_radius_m", 1e300)  # type: ignore[attr-defined]
    node = EcuNode(controller=controller)
    out = drive(node, 100)
    sent = commands(out)
    assert sent, "the ECU sent no command"
    assert set(sent.values()) == {(DRIVER_BAR, 0, 0)}  # the driver's pressure, ABS off
    assert node.state is EcuState.FAULT
    assert node.controller_faults > 0
    assert "OverflowError" in (node.last_controller_error or "")
    statuses = [s for _, s in out if s["name"] == "ECU_STATUS"]
    assert statuses and statuses[-1]["EcuState"] == "FAULT"
    assert statuses[-1]["FaultSinceLastStatus"] == 1


@pytest.mark.parametrize(
    "failure", ["overflow", "zero_division", "math_domain", "nan", "inf", "-inf"]
)
def test_a_failed_step_hands_back_to_the_driver_then_the_controller_is_retried(
    failure: str,
) -> None:
    controller = Failing(failure)
    node = EcuNode(controller=controller)
    out = drive(node, 30)
    sent = commands(out)
    assert sent[0] == sent[1] == sent[2] == (42.0, 1, 0)
    # The fourth step failed: its command is the FAULT one, at once.
    assert sent[3] == (DRIVER_BAR, 0, 0)
    assert node.controller_faults == 1
    # FAULT for recovery_frames control steps, the controller not stepped meanwhile...
    for k in range(4, 4 + RECOVERY):
        assert sent[k] == (DRIVER_BAR, 0, 0), k
    assert len(controller.calls) == 30 - RECOVERY
    # ...then back to it, from its initial state.
    assert sent[4 + RECOVERY] == (42.0, 1, 0)
    assert node.state is EcuState.ACTIVE
    statuses = [s for _, s in out if s["name"] == "ECU_STATUS"]  # at 0, 100 and 200 ms
    assert [s["FaultSinceLastStatus"] for s in statuses] == [0, 1, 0]
    assert [s["EcuState"] for s in statuses] == ["ACTIVE"] * 3


def test_every_failure_is_counted_and_the_last_error_kept() -> None:
    controller = Failing("overflow", frozenset({0, 1 + RECOVERY}))
    node = EcuNode(controller=controller)
    drive(node, 40)
    assert node.controller_faults == 2
    assert node.last_controller_error == "OverflowError: math range error"


def test_a_failed_step_in_the_time_triggered_task_is_a_fault_too() -> None:
    node = EcuNode(EcuConfig(trigger="time", period_ns=10 * MS, phase_ns=5 * MS),
                   controller=Failing("nan"))  # fmt: skip
    sent = commands(drive(node, 30))
    assert node.controller_faults == 1
    assert (DRIVER_BAR, 0, 0) in sent.values()
    assert node.state is EcuState.ACTIVE


@dataclass
class SplitFailing(Failing):
    """A split controller (begin_step / end_step) whose end_step raises at ``fail_at``."""

    ends: int = 0

    def begin_step(self, state: int, measurement: Measurement, dt_s: float) -> tuple[Command, int]:
        self.calls.append(measurement)
        return Command(42.0, 420.0, True, 0.1), state + 1

    def end_step(self, pending: int) -> int:
        self.ends += 1
        if self.ends - 1 in self.fail_at:
            raise ZeroDivisionError("float division by zero")
        return pending


def test_a_split_controller_whose_next_state_fails_is_a_fault() -> None:
    controller = SplitFailing("unused")
    node = EcuNode(controller=controller)
    sent = commands(drive(node, 30))
    assert node.controller_faults == 1
    assert "ZeroDivisionError" in (node.last_controller_error or "")
    assert (DRIVER_BAR, 0, 0) in sent.values()
    assert node.state is EcuState.ACTIVE  # retried after the FAULT


def test_a_slip_estimate_that_is_not_a_number_does_not_end_the_status() -> None:
    @dataclass
    class NanSlip(Failing):
        def step(self, state: int, measurement: Measurement, dt_s: float) -> tuple[int, Command]:
            return state, Command(42.0, 420.0, True, math.nan)

    node = EcuNode(controller=NanSlip("unused"))
    out = drive(node, 30)
    statuses = [s for _, s in out if s["name"] == "ECU_STATUS"]
    assert statuses and all(s["SlipEstimate"] == 0.0 for s in statuses)


class FailingEstimator(SpeedEstimator):
    """The reference-speed filter, raising OverflowError at its calls in ``FAIL_AT``."""

    FAIL_AT = frozenset({3})
    calls: ClassVar[list[int]] = []

    def step(self, state: SpeedEstimate, *args: Any, **kwargs: Any) -> SpeedEstimate:
        FailingEstimator.calls.append(1)
        if len(FailingEstimator.calls) - 1 in self.FAIL_AT:
            math.exp(1e6)
        return super().step(state, *args, **kwargs)


def test_a_failed_speed_estimate_is_a_controller_fault_too() -> None:
    node = EcuNode(EcuConfig(vehicle_speed="estimated"), controller=Failing("unused", frozenset()))
    FailingEstimator.calls.clear()
    node._estimator = FailingEstimator()
    sent = commands(drive(node, 30))
    assert node.controller_faults == 1
    assert node.last_controller_error == "OverflowError: math range error"
    # Without LONG_ACCEL the estimated ECU does not control (no command); the failed estimate
    # is a FAULT: the driver's pressure for recovery_frames steps, then as before.
    assert sent == {k: (DRIVER_BAR, 0, 0) for k in range(3, 4 + RECOVERY)}
    assert len(FailingEstimator.calls) == 30  # the filter is not held: it sees every frame


def test_a_split_controller_fault_counts_from_the_step_that_left_its_state() -> None:
    # The FAULT starts at the step whose end_step failed (its time known), so the reference
    # kept over the FAULT advances by the whole FAULT's duration, as after any FAULT.
    controller = SplitFailing("unused")
    node = EcuNode(controller=controller)
    drive(node, 3)
    node.on_frame(wheel_speed(3), 30 * MS)  # step 4: its end_step fails when settled
    node.settle()
    assert node.controller_faults == 1 and node.state is EcuState.FAULT
    assert node._fault_since_ns == 30 * MS
