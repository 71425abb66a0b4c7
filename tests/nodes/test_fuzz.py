"""Fuzz and property tests of both nodes' receive supervision.

Two families:

- Whole stops under random frames (:class:`tools.campaign.inject.FuzzNode` in the frame loop and the
  simulated bus): the stop completes, rejections are counted on ``ECU_STATUS``.
- Over 1,000,000 generated frames straight into the pure nodes (``EcuNode``, ``PlantNode``),
  in chunks, each compared frame by frame with an independent reference of the documented
  supervision (:mod:`tests.helpers.rx_reference`): random standard and extended ids, lengths
  0..8 and the CAN FD lengths 12..64, random payloads with a correct CRC, every counter delta
  0..14, replays at ages 0..20, race-ahead frames, wrong CRCs, out-of-range values, invalid
  measurements, lost frames and silent senders (:mod:`tests.helpers.fuzz_frames`). Asserted per
  frame: no exception, every rejection counted by message and reason, the state (FAULT exactly
  when the reference says), no signal taken from a rejected frame (the measurement the
  controller is stepped with, the FAULT command's driver pressure, the plant's commanded
  pressure), ``ECU_STATUS`` (``RejectedFrames`` saturating at 65535, state, fault bits). The
  tests at the end run the same harness against deliberately wrong nodes: it must fail them.
"""

from __future__ import annotations

import contextlib
import random
from collections.abc import Iterator
from dataclasses import replace

import pytest

from dbc.codec import Codec
from dbc.errors import FrameError
from dbc.frame import Frame
from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.supervision import Reason
from plant.config import PlantConfig
from plant.driver import PanicStop
from plant.node import PlantNode
from tests.helpers.frame_loop import SentFrame, run_frame_loop
from tests.helpers.fuzz_frames import (
    ATTACK_KINDS,
    MAX_REPLAY_AGE,
    PHASES,
    GenuineSender,
    Traffic,
    receiver_traffic,
)
from tests.helpers.rx_reference import (
    EcuReference,
    PlantReference,
    brake_demand_rules,
    wheel_speed_rules,
)
from tests.nodes.fuzz_harness import (
    MUTATION_FRAMES,
    STATUS_ID,
    RecordingController,
    drive_ecu,
    drive_plant,
    ecu_run,
    fuzz_plant_config,
    plant_run,
    plant_traffic,
)
from tools.campaign.cases import Case, Perturbation, make_plant, run_sim
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.inject import FuzzNode
from tools.common.stop import Stop

CODEC = Codec()
ECU_RX = [CODEC.frame_id("WHEEL_SPEED"), CODEC.frame_id("BRAKE_DEMAND")]
PLANT_RX = [CODEC.frame_id("BRAKE_PRESSURE_CMD")]
OTHER = [0x000, 0x0A8, CODEC.frame_id("ECU_STATUS"), CODEC.frame_id("PLANT_STATE"), 0x7FF]
MS = 1_000_000


def _loop(
    fuzz: FuzzNode | None, speed_kmh: float = 50.0
) -> tuple[PlantNode, EcuNode, list[SentFrame]]:
    plant = PlantNode(PlantConfig(initial_speed_m_s=speed_kmh / 3.6), codec=CODEC)
    ecu = EcuNode(EcuConfig(controller_options={"mu0": 0.85}), codec=CODEC)
    frames: list[SentFrame] = []
    nodes = [plant, ecu] if fuzz is None else [plant, ecu, fuzz]
    run_frame_loop(nodes, until_ns=10**10, stop=lambda: plant.finished, sink=frames.append)
    return plant, ecu, frames


def _status_rejected(frames: list[SentFrame]) -> list[int]:
    status_id = CODEC.frame_id("ECU_STATUS")
    return [
        int(CODEC.decode(f.frame).signals["RejectedFrames"])
        for f in frames
        if f.sender == 1 and f.frame.arbitration_id == status_id
    ]


@pytest.mark.parametrize("seed", [1, 2])
def test_fuzz_on_every_id_is_rejected_and_counted(seed: int) -> None:
    # A random frame every 0.5 ms on the ECU's, the plant's and other ids, during the stop.
    fuzz = FuzzNode(
        CODEC, ECU_RX + PLANT_RX + OTHER, seed, gap_ns=MS // 2, start_ns=200 * MS, end_ns=900 * MS
    )
    plant, ecu, frames = _loop(fuzz)
    assert plant.finished and plant.stopping_distance_m is not None
    ecu_ids = {*ECU_RX}
    bad_for_ecu = sum(
        n
        for (ident, kind), n in fuzz.sent.items()
        if ident in ecu_ids and kind in ("random", "range", "length")
    )
    rej = ecu.rejected
    # Bad CRC, wrong length, out of range: exactly the fuzz frames of those kinds on its ids.
    assert rej[Reason.CRC] + rej[Reason.LENGTH] + rej[Reason.RANGE] == bad_for_ecu > 0
    bad_for_plant = sum(
        n
        for (ident, kind), n in fuzz.sent.items()
        if ident in PLANT_RX and kind in ("random", "range", "length")
    )
    assert sum(plant.rejected[k] for k in ("crc", "length", "range")) == bad_for_plant > 0
    # ECU_STATUS reports the running count: non-decreasing, and the last one is the total at
    # its time (no rejections arrive after the fuzz stops at 0.9 s... except counter resyncs).
    reported = _status_rejected(frames)
    assert reported == sorted(reported)
    assert reported[-1] == ecu.rejected_total
    # It kept controlling with the valid frames: commands kept coming after the fuzz ended.
    cmd_id = CODEC.frame_id("BRAKE_PRESSURE_CMD")
    assert any(
        f.t_ns > 950 * MS and f.frame.arbitration_id == cmd_id and f.sender == 1 for f in frames
    )
    assert ecu.state.value in ("ACTIVE", "STANDBY")


def test_fuzz_on_foreign_ids_changes_nothing() -> None:
    # With no bus time (frame loop), frames on ids the nodes do not consume are ignored and not
    # counted, and change nothing: the plant's integration is cut only by a command it takes,
    # so the stop is the same to the bit.
    fuzz = FuzzNode(CODEC, [0x000, 0x123, 0x7FF], 3, gap_ns=MS // 4, mix={"random": 1.0})
    clean_plant, clean_ecu, clean = _loop(None)
    plant, ecu, fuzzed = _loop(fuzz)
    assert sum(fuzz.sent.values()) > 1000
    assert ecu.rejected_total == clean_ecu.rejected_total == 0
    assert sum(plant.rejected.values()) == 0
    assert plant.stopping_distance_m == clean_plant.stopping_distance_m
    assert plant.state == clean_plant.state

    def cmd_times(fs: list[SentFrame]) -> list[int]:
        return [f.t_ns for f in fs if f.sender == 1]

    assert cmd_times(fuzzed) == cmd_times(clean)


def test_flood_at_full_bus_rate_below_our_priority_keeps_braking() -> None:
    # A low-priority flood occupies the bus whenever it is idle; our frames still win every
    # arbitration and wait at most one frame: the stop still meets the criteria.
    case = Case("flood", Stop(road="dry", speed_kmh=80.0), Perturbation(), seed=5)
    rec = run_sim(case)
    baseline = evaluate(case, rec, Criteria())
    from tools.campaign.inject import FaultInjector
    from tools.campaign.trace import BoundedTrace
    from vbus.sim import Simulation

    samples = BoundedTrace(limit=None)  # as run_sim keeps it
    plant = make_plant(case, CODEC, samples)
    injector = FaultInjector(plant, CODEC)
    ecu = EcuNode(EcuConfig(controller_options=case.stop.controller_options()), codec=CODEC)
    # One frame per 200 µs: faster than an 8-byte frame takes (222-270 µs), so the bus is full.
    fuzz = FuzzNode(CODEC, [0x700, 0x7FF], 9, gap_ns=200_000, mix={"random": 1.0})
    sim = Simulation(case.perturbation.timing_profile(case.seed), message_name=CODEC.message_name)
    for name, node in (("plant", injector), ("ecu", ecu), ("fuzz", fuzz)):
        sim.add_node(name, node)
    result = sim.run(until_ns=30 * 10**9, stop=lambda: plant.finished)
    assert result.utilisation > 0.85
    from tools.campaign.cases import record

    row = evaluate(case, record(plant, injector, samples), Criteria())
    assert row.passed, row.verdicts
    assert row.metrics.distance_ratio == pytest.approx(baseline.metrics.distance_ratio, rel=0.05)
    assert ecu.rejected_total == 0


def test_replayed_and_out_of_range_frames_only() -> None:
    fuzz = FuzzNode(
        CODEC, ECU_RX, 4, gap_ns=7 * MS, start_ns=100 * MS, mix={"replay": 0.5, "range": 0.5}
    )
    plant, ecu, frames = _loop(fuzz, speed_kmh=40.0)
    assert plant.finished
    on_ecu = sum(n for (i, k), n in fuzz.sent.items() if k == "range" and i in ECU_RX)
    assert ecu.rejected[Reason.RANGE] == on_ecu
    assert _status_rejected(frames)[-1] <= ecu.rejected_total
    assert replace(Criteria()).lock_slip == 0.9


# ---------------------------------------------------------------------------------------------
# Over a million frames against the reference


# 7 x 100,000 to the ECU, 3 x 100,000 to the plant, 80,000 in the saturation test: 1,080,000.
ECU_CHUNKS = 7
ECU_CHUNK_FRAMES = 100_000
PLANT_CHUNKS = 3
PLANT_CHUNK_FRAMES = 100_000


def _assert_traffic_covered(traffic: Traffic) -> None:
    assert set(traffic.kinds) == {*ATTACK_KINDS, "genuine", "race"}, traffic.kinds
    assert traffic.replay_ages == set(range(MAX_REPLAY_AGE + 1))
    assert set(traffic.phases) == {phase.name for phase, _ in PHASES}


@pytest.mark.parametrize("chunk", range(ECU_CHUNKS))
def test_ecu_matches_the_reference_frame_by_frame(chunk: int) -> None:
    # The last chunk runs the ECU's own controller (the default FBL+PID: ABS engages on
    # random speeds), the others a recording one that shows every measurement stepped with.
    # Two chunks deliver some frames before the deadlines already due (a host stall).
    recorded = chunk != ECU_CHUNKS - 1
    ecu, ref, tally, traffic = ecu_run(
        1000 + chunk, ECU_CHUNK_FRAMES, recorded=recorded, stalls=chunk in (2, 4)
    )
    assert tally.frames >= ECU_CHUNK_FRAMES
    _assert_traffic_covered(traffic)
    # What the chunk exercised (the reference's own record): so that it cannot pass by
    # sending nothing that matters.
    for message in (ref.ws, ref.bd):
        assert message.deltas == set(range(15)), message.deltas
        reasons = {r for r, n in message.counts.items() if n > 0}
        validity = {"invalid"} if message.rules.validity else set()
        assert reasons == {"crc", "length", "range", "repeated", "conflict", "counter"} | validity
        assert message.failures_by_window > 0 and message.recoveries > 0
    assert ref.ws.failures_by_timeout + ref.bd.failures_by_timeout > 0
    assert tally.states == {"INIT", "HEALTHY", "FAULT"} and tally.fault_entries > 10
    assert tally.statuses > 100 and tally.commands > 1000
    # The end state, once more through the public counters.
    assert ecu.rejected_total == ref.rejected_total()


@pytest.mark.parametrize("chunk", range(PLANT_CHUNKS))
def test_plant_matches_the_reference_frame_by_frame(chunk: int) -> None:
    plant, ref, tally, traffic = plant_run(2000 + chunk, PLANT_CHUNK_FRAMES)
    assert tally.frames >= PLANT_CHUNK_FRAMES
    _assert_traffic_covered(traffic)
    assert ref.deltas == set(range(15))
    # Every reason but auth and resync (no key: nothing is authenticated).
    unauthenticated = ("auth", "resync")
    assert all(n > 0 for r, n in ref.counts.items() if r not in unauthenticated)
    assert all(ref.counts[r] == 0 for r in unauthenticated)
    assert ref.accepted > 1000
    assert sum(plant.rejected.values()) == sum(ref.counts.values())


SATURATION_BAD_FRAMES = 80_000


def test_rejected_frames_saturates_at_65535_on_ecu_status() -> None:
    # 80,000 bad-CRC WHEEL_SPEED frames, 100 per ms between genuine ones, then a quiet second:
    # every ECU_STATUS on the way is checked against the reference's count, saturated.
    ws, bd = GenuineSender(wheel_speed_rules()), GenuineSender(brake_demand_rules())
    rng = random.Random("saturation")

    def traffic() -> Iterator[tuple[int, Frame]]:
        sent = 0
        for k in range(2000):
            t = k * 10 * MS
            if k % 2 == 0:
                yield t, bd.send(rng)
            yield t, ws.send(rng)
            latest = ws.history[-1].data
            bad = Frame(ws.rules.frame_id, bytes([latest[0] ^ 0x5A]) + latest[1:])  # CRC only
            for j in range(100 if sent < SATURATION_BAD_FRAMES else 0):
                yield t + (j + 1) * 90_000, bad
                sent += 1

    recorder = RecordingController()
    ecu = EcuNode(codec=CODEC, controller=recorder)
    ref = EcuReference.default()
    tally = drive_ecu(ecu, ref, traffic(), recorder)
    assert ref.ws.counts["crc"] == ecu.rejected_total == SATURATION_BAD_FRAMES
    assert tally.statuses >= 199
    # The last status, after the flood: saturated, and the ECU has recovered.
    status = ecu.on_tick(ecu.next_deadline_ns())
    decoded = [CODEC.decode(f).signals for f in status if f.arbitration_id == STATUS_ID]
    assert decoded[-1]["RejectedFrames"] == 65535
    assert decoded[-1]["EcuState"] == "STANDBY"


# ---------------------------------------------------------------------------------------------
# The harness fails wrong nodes (each comparison can fail)


@pytest.mark.parametrize(
    "config",
    [
        EcuConfig(max_delta_counter=4),
        EcuConfig(max_delta_counter=2),
        EcuConfig(max_errors_in_window=3),
        EcuConfig(error_window_frames=9),
        EcuConfig(recovery_frames=4),
        EcuConfig(timeout_factor=5),
    ],
    ids=["delta4", "delta2", "errors3", "window9", "recovery4", "timeout5"],
)
def test_the_harness_fails_an_ecu_with_other_rules(config: EcuConfig) -> None:
    with pytest.raises(AssertionError):
        ecu_run(7, MUTATION_FRAMES, config=config)


class _EagerDemandEcu(EcuNode):
    """A wrong ECU: takes the driver's pressure from every BRAKE_DEMAND that decodes,
    before the counter check (a signal updated by a rejected frame)."""

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        if frame == Frame(CODEC.frame_id("BRAKE_DEMAND"), frame.data):
            with contextlib.suppress(FrameError):
                self._driver_bar = float(CODEC.decode(frame).signals["DriverPressure"])
        return super().on_frame(frame, now_ns)


class _EagerPlant(PlantNode):
    """A wrong plant: a repeated command (counter delta 0) is applied, though counted."""

    def on_frame(self, frame: Frame, now_ns: int) -> list[Frame]:
        repeated = self.rejected["repeated"]
        out = super().on_frame(frame, now_ns)
        if self.rejected["repeated"] > repeated:
            self._cmd_bar = float(CODEC.decode(frame).signals["PressureCmd"])
        return out


def test_the_harness_fails_an_ecu_that_takes_a_signal_from_a_rejected_frame() -> None:
    recorder = RecordingController()
    ecu = _EagerDemandEcu(codec=CODEC, controller=recorder)
    senders = [GenuineSender(wheel_speed_rules()), GenuineSender(brake_demand_rules())]
    frames = receiver_traffic(7, senders, MUTATION_FRAMES, Traffic())
    with pytest.raises(AssertionError, match=r"controller stepped with|FAULT command"):
        drive_ecu(ecu, EcuReference.default(), frames, recorder)


def test_the_harness_fails_a_plant_that_applies_a_repeated_command() -> None:
    plant = _EagerPlant(fuzz_plant_config(), codec=CODEC)
    frames = plant_traffic(7, MUTATION_FRAMES, Traffic())
    with pytest.raises(AssertionError, match="commanded pressure"):
        drive_plant(plant, PlantReference(), frames)


def test_the_harness_fails_a_plant_with_another_counter_rule() -> None:
    with pytest.raises(AssertionError, match="plant counts"):
        plant_run(
            7,
            MUTATION_FRAMES,
            config=PlantConfig(
                initial_speed_m_s=40.0,
                driver=PanicStop(0.0),
                max_duration_ns=None,
                max_delta_counter=4,
            ),
        )
