"""Tier 1: exact schedules and timeout edges on the simulated clock (no randomness)."""

from __future__ import annotations

import pytest

from dbc.codec import Codec
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from plant.config import PlantConfig
from plant.node import PlantNode
from tests.helpers.frame_loop import SentFrame, run_frame_loop
from tools.campaign.inject import ContentFault, FaultInjector
from tools.campaign.send_impairment import SendImpairment
from vbus.timing import MessageProfile

MS = 1_000_000
CODEC = Codec()
WS = CODEC.frame_id("WHEEL_SPEED")


def _ws(counter: int) -> object:
    return CODEC.encode(
        "WHEEL_SPEED",
        {"WheelSpeed": 70.0, "VehicleSpeed": 22.0, "WheelSpeedValid": 1, "VehicleSpeedValid": 1},
        counter,
    )


def _bd(counter: int) -> object:
    return CODEC.encode("BRAKE_DEMAND", {"DriverPressure": 100.0, "PedalPressed": 1}, counter)


@pytest.mark.parametrize("period_ms", [1, 10, 20])
def test_fault_exactly_at_the_rx_timeout_not_one_ns_before(period_ms: int) -> None:
    period = period_ms * MS
    ecu = EcuNode(EcuConfig(wheel_speed_period_ns=period, brake_demand_period_ns=10**9))
    ecu.on_frame(_bd(0), 0)  # type: ignore[arg-type]
    last = 5 * period
    for k in range(6):
        ecu.on_frame(_ws(k), k * period)  # type: ignore[arg-type]
    timeout = ecu.config.timeout_factor * period
    assert "FaultRxTimeout" not in ecu.faults(last + timeout - 1)
    ecu.on_tick(last + timeout - 1)
    assert ecu.state is not EcuState.FAULT
    assert ecu.next_deadline_ns() <= last + timeout
    ecu.on_tick(last + timeout)
    assert ecu.state is EcuState.FAULT
    assert "FaultRxTimeout" in ecu.faults(last + timeout)


def test_recovery_after_exactly_recovery_frames_good_frames() -> None:
    ecu = EcuNode(EcuConfig(brake_demand_period_ns=10**9))
    ecu.on_frame(_bd(0), 0)  # type: ignore[arg-type]
    ecu.on_frame(_ws(0), 0)  # type: ignore[arg-type]
    period = CODEC.period_ns("WHEEL_SPEED")
    assert period is not None
    timeout = ecu.config.timeout_factor * period
    ecu.on_tick(timeout - 1)
    assert ecu.state is not EcuState.FAULT
    ecu.on_tick(timeout)  # the input died: timeout at exactly timeout_factor periods
    assert ecu.state is EcuState.FAULT
    n = ecu.config.recovery_frames
    for k in range(1, n):
        ecu.on_frame(_ws(k), timeout + k * period)  # type: ignore[arg-type]
        assert ecu.state is EcuState.FAULT, k
    ecu.on_frame(_ws(n), timeout + n * period)  # type: ignore[arg-type]
    assert ecu.state in (EcuState.STANDBY, EcuState.ACTIVE)


def _injected_run(
    fault: ContentFault, period_ms: int = 10
) -> tuple[FaultInjector, list[SentFrame]]:
    plant = PlantNode(PlantConfig(initial_speed_m_s=50 / 3.6, wheel_speed_period_ns=period_ms * MS))
    injector = FaultInjector(plant, CODEC, fault)
    ecu = EcuNode(EcuConfig(wheel_speed_period_ns=period_ms * MS))
    frames: list[SentFrame] = []
    run_frame_loop([injector, ecu], until_ns=10**9, stop=lambda: plant.finished, sink=frames.append)
    return injector, frames


def test_sensor_stop_suppresses_exactly_the_window_and_the_schedule_resumes() -> None:
    injector, frames = _injected_run(
        ContentFault("sensor-stop", start_ns=300 * MS, end_ns=400 * MS)
    )
    times = [f.t_ns for f in frames if f.sender == 0 and f.frame.arbitration_id == WS]
    assert injector.fault_times_ns == [k * 10 * MS for k in range(30, 40)]
    expected = [k * 10 * MS for k in range(len(times) + 10) if not 30 <= k < 40]
    assert times == expected[: len(times)]


def test_frozen_counter_window_repeats_one_counter() -> None:
    _, frames = _injected_run(ContentFault("frozen-counter", start_ns=200 * MS, end_ns=260 * MS))
    counters = {
        f.t_ns: CODEC.decode(f.frame).counter
        for f in frames
        if f.sender == 0 and f.frame.arbitration_id == WS
    }
    frozen = {counters[t * MS] for t in range(200, 260, 10)}
    assert frozen == {counters[190 * MS]}
    assert counters[260 * MS] == 26 % 15


def test_send_impairment_latency_is_exact() -> None:
    impair = SendImpairment({"WHEEL_SPEED": MessageProfile(latency_ns=3 * MS)}, CODEC, seed=0)
    frame = _ws(0)
    impair.submit([frame], 10 * MS)  # type: ignore[list-item]
    assert impair.next_release_ns() == 13 * MS
    assert impair.release(13 * MS - 1) == []
    assert impair.release(13 * MS) == [frame]


def test_one_lost_frame_at_the_counter_wrap_is_tolerated() -> None:
    ecu = EcuNode(EcuConfig(brake_demand_period_ns=10**9))
    ecu.on_frame(_bd(0), 0)  # type: ignore[arg-type]
    for k in range(14):  # counters 0..13; counter 14 is lost
        ecu.on_frame(_ws(k), k * 10 * MS)  # type: ignore[arg-type]
    ecu.on_frame(_ws(15), 150 * MS)  # type: ignore[arg-type]  # counter 0 after the wrap
    assert ecu.rejected_total == 0  # counters run 0..14: 13 -> 0 is one lost frame
