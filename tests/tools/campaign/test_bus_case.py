""":class:`tools.campaign.bus.BusCase`, a bus-target case as one node, in simulated time: parked
until the ECU is ready, then the case's stop on the campaign's running counters, its content
fault acting on the renumbered frames."""

from __future__ import annotations

from dataclasses import dataclass, field

import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from plant.node import PlantNode
from tools.campaign.bus import BusCase, OnRunningCounters
from tools.campaign.cases import Case, Perturbation, make_plant, record
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.inject import FaultInjector
from tools.campaign.records import JitterRow
from tools.campaign.trace import TRACE_SAMPLES_MAX, BoundedTrace
from tools.common.ecu_readiness import EcuReadiness
from tools.common.parked import ParkedCar
from tools.common.stop import Stop
from vbus.presets import preset
from vbus.sim import Simulation

CODEC = Codec()
S = 1_000_000_000
MS = 1_000_000
DRY_50 = Stop(road="dry", speed_kmh=50.0)


def _case(fault: str = "none") -> Case:
    return Case(f"bus_dry_50kmh_T10_J0_{fault}", DRY_50, Perturbation(fault=fault), 1)  # type: ignore[arg-type]


@dataclass
class _Hosted:
    """A case as run_bus hosts it: the node, and what its row is made of."""

    case: Case
    node: BusCase
    plant: PlantNode
    injector: FaultInjector
    samples: BoundedTrace = field(default_factory=lambda: BoundedTrace(TRACE_SAMPLES_MAX))

    def row(self) -> JitterRow:
        return evaluate(self.case, record(self.plant, self.injector, self.samples), Criteria())


def _host(case: Case, counters: dict[str, int], pause_ns: int, wait_ns: int) -> _Hosted:
    samples = BoundedTrace(TRACE_SAMPLES_MAX)  # the bus target's
    plant = make_plant(case, CODEC, samples)
    readiness = EcuReadiness.of_plant(plant.config, CODEC)
    car = ParkedCar(plant.config, CODEC, None, counters)
    fault = case.perturbation.content_fault()
    injector = FaultInjector(OnRunningCounters(plant, car), CODEC, fault, seed=case.seed)
    node = BusCase(injector, car, readiness, pause_ns, wait_ns, 10 * S)
    return _Hosted(case, node, plant, injector, samples)


def _run(node: BusCase, ecu: EcuNode | None) -> None:
    sim = Simulation(preset("ideal"), message_name=CODEC.message_name)
    sim.add_node("plant", node)
    if ecu is not None:
        sim.add_node("ecu", ecu)
    sim.run(until_ns=30 * S, stop=lambda: node.finished)


class _Watched(EcuNode):
    """Our ECU (FBL+PID), noting whether it was ever in FAULT at a tick."""

    def __init__(self) -> None:
        super().__init__(EcuConfig(controller="fblpid"), codec=CODEC)
        self.faulted = False

    def on_tick(self, now_ns: int) -> list[Frame]:
        out = super().on_tick(now_ns)
        self.faulted |= self.state is EcuState.FAULT
        return out


def test_a_ready_ecu_gets_each_stop_at_the_end_of_the_pause_on_running_counters() -> None:
    counters: dict[str, int] = {}
    ecu = _Watched()
    first = _host(_case(), counters, 500 * MS, 5 * S)
    _run(first.node, ecu)
    # The ECU was ready (three STANDBY statuses, 100 ms apart) before the pause was over.
    assert first.node.start_ns == 500 * MS and first.node.ecu_ready_at_start
    assert first.node.finished and not first.node.timed_out and first.row().passed
    after_first = dict(counters)
    assert after_first["WHEEL_SPEED"] > 50  # the pause's frames and the stop's, one counter
    # The same ECU, a second case: its counters run on, the ECU sees no jump, no FAULT.
    second = _host(_case(), counters, 500 * MS, 5 * S)
    _run(second.node, ecu)
    assert second.node.ecu_ready_at_start and second.node.finished and second.row().passed
    assert counters["WHEEL_SPEED"] > after_first["WHEEL_SPEED"]
    assert ecu.rejected_total == 0 and not ecu.faulted


@pytest.mark.parametrize("fault", ["crc", "frozen-counter", "replay", "sensor-stop"])
def test_the_content_fault_reaches_the_ecu_through_the_renumbering(fault: str) -> None:
    # The fault acts on the renumbered frames: a frozen counter stays frozen, a replayed frame
    # is an old one, a bad CRC stays bad (a renumbering after the injector would decode the
    # faulted frame and raise on a bad CRC, and renumber a frozen counter or a replay into
    # good frames).
    ecu = _Watched()
    hosted = _host(_case(fault), {}, 500 * MS, 5 * S)
    _run(hosted.node, ecu)
    row = hosted.row()
    assert row.passed, row.verdicts
    assert row.verdicts.fault_entry == "pass" and ecu.faulted
    if fault != "sensor-stop":
        # Every frame the fault hit, rejected by the ECU (a replay: at least the first).
        assert ecu.rejected_total >= (1 if fault == "replay" else row.metrics.faulted_frames)


def test_with_no_ecu_the_stop_starts_when_the_wait_is_over() -> None:
    hosted = _host(_case(), {}, 300 * MS, 200 * MS)
    _run(hosted.node, None)
    assert hosted.node.start_ns == 500 * MS and hosted.node.ecu_ready_at_start is False
    assert hosted.node.finished


def _status(counter: int, rejected: int = 0) -> Frame:
    signals = {
        "EcuState": "STANDBY",
        "FaultSinceLastStatus": 0,
        "Controller": 0,
        "FaultRxTimeout": 0,
        "FaultCrc": 0,
        "FaultCounter": 0,
        "FaultRange": 0,
        "RejectedFrames": rejected,
        "SlipEstimate": 0.0,
        "AuthFailures": 0,
    }
    return CODEC.encode("ECU_STATUS", signals, counter)


def test_the_first_status_of_a_stop_is_judged_against_the_counter_heard_while_parked() -> None:
    # Three ready statuses start the stop (no pause); a stranger then repeats the last counter
    # with a count of 9999 before the ECU's next frame: refused by readiness and by the stop's
    # injector alike, which does not take it for the first frame of a new stream.
    hosted = _host(_case(), {}, 0, 10 * S)
    node, injector = hosted.node, hosted.injector
    for i in range(3):
        node.on_frame(_status(i), i * S // 10)
    assert node.start_ns is not None
    node.on_frame(_status(2, rejected=9999), 250_000_000)
    node.on_frame(_status(3), 300_000_000)
    believed = [s.rejected for s in injector.recording.status]
    assert 9999 not in believed
    assert injector.recording.status_out_of_sequence == 1
    assert believed == [0]  # the ECU's own next frame: 3 steps 1 from the 2 heard parked


def test_a_frame_at_the_end_of_the_stop_ends_it_as_timed_out() -> None:
    # The plant's own limit is the case's (--max-s): a frame at the end must not take the plant
    # there first and end the case as if it had finished, its reason lost.
    hosted = _host(_case(), {}, 0, 0)
    node = hosted.node
    node.on_tick(0)
    assert node.start_ns == 0
    assert node.on_frame(_status(0), 10 * S) == []
    assert node.timed_out and node.finished
    assert hosted.plant.time_ns < 10 * S
