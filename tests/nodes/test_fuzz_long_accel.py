"""Fuzz of the estimating ECU's third consumed message, LONG_ACCEL, against the independent
reference of :mod:`tests.helpers.rx_reference` (its documented rules, its own decoder and CRC).

Genuine WHEEL_SPEED (VehicleSpeedValid 0: an estimating ECU never reads it) and BRAKE_DEMAND
arrive on time; LONG_ACCEL arrives as a mix of genuine frames, lost frames, bad CRCs, wrong
lengths, out-of-range values, invalid samples, random counters and re-protected mutations.
After every LONG_ACCEL frame the ECU's counts by reason for the message and its FAULT state
must be the reference's; WHEEL_SPEED and BRAKE_DEMAND are never rejected.
"""

from __future__ import annotations

import random

import pytest

from ecu.config import EcuConfig
from ecu.node import EcuNode
from ecu.status import EcuState
from tests.helpers.fuzz_frames import (
    bad_crc_frame,
    e2e_protect,
    forged_frame,
    mutated_frame,
    random_e2e_frame,
    range_frame,
    wrong_length_frame,
)
from tests.helpers.rx_reference import (
    FRAME_REASONS,
    MessageReference,
    estimated_wheel_speed_rules,
    long_accel_rules,
)
from tests.nodes.nodekit import MS, brake_demand, wheel_speed


@pytest.mark.parametrize("seed", range(4))
def test_long_accel_supervision_matches_the_reference(seed: int) -> None:
    rng = random.Random(seed)
    rules = long_accel_rules()
    reference = MessageReference(rules)
    ecu = EcuNode(EcuConfig(controller="none", vehicle_speed="estimated"))
    counter = 0
    faults_seen = 0
    for k in range(1500):
        now = k * 10 * MS
        roll = rng.random()
        frame = forged_frame(rng, rules, counter, e2e_protect, invalid_p=0.0)
        counter += 1
        if roll < 0.08:
            frame = None  # lost
        elif roll < 0.12:
            frame = bad_crc_frame(rng, frame)
        elif roll < 0.15:
            frame = wrong_length_frame(rng, rules)
        elif roll < 0.18:
            frame = range_frame(rng, rules, counter - 1, e2e_protect)
        elif roll < 0.21:
            frame = forged_frame(rng, rules, counter - 1, e2e_protect, invalid_p=1.0)
        elif roll < 0.24:
            frame = random_e2e_frame(rng, rules, e2e_protect)
        elif roll < 0.27:
            frame = mutated_frame(rng, rules, frame, e2e_protect)
        elif roll < 0.30:
            counter += rng.randint(1, 6)  # a burst lost before this one
            frame = forged_frame(rng, rules, counter, e2e_protect, invalid_p=0.0)
            counter += 1
        ecu.on_tick(now)
        reference.advance(now)
        if frame is not None:
            reason = reference.receive(frame.data, now)
            ecu.on_frame(frame, now)
            got = {r.value: n for r, n in ecu.rejected_by_message["LONG_ACCEL"].items()}
            want = {r: reference.counts.get(r, 0) for r in FRAME_REASONS}
            assert {r: got[r] for r in FRAME_REASONS} == want, (k, reason)
        ecu.on_frame(wheel_speed(k % 15, 60.0, 0.0, 1, 0), now)
        if k % 2 == 0:
            ecu.on_frame(brake_demand((k // 2) % 15, 0.0), now)
        failed = bool(reference.failure)
        assert (ecu.state is EcuState.FAULT) == failed, (k, ecu.state, reference.failure)
        faults_seen += failed
    assert faults_seen > 0 and reference.recoveries > 0  # both directions exercised
    others = ecu.rejected_by_message
    assert sum(others["WHEEL_SPEED"].values()) == sum(others["BRAKE_DEMAND"].values()) == 0


def test_estimating_ecu_wheel_speed_rules_ignore_vehicle_speed_validity() -> None:
    """The reference's WHEEL_SPEED rules of an estimating ECU check WheelSpeedValid only."""
    assert estimated_wheel_speed_rules().validity == ("WheelSpeedValid",)
