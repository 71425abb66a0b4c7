"""Replicas of a jitter case: replica k of N starts the plant k/N of the WHEEL_SPEED period after
the pedal with its seeds k further, replica 0 is the case's own run, a case passes only if every
replica does, and each replica is a job of its own."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import can
import pytest

from dbc.codec import Codec
from dbc.frame import Frame
from tools.campaign.attacks import attack_cases
from tools.campaign.cases import Case, grid, plant_config
from tools.campaign.criteria import Criteria
from tools.campaign.records import JitterRow, ReplicaOutcome
from tools.campaign.replicas import (
    CaseReplica,
    Gather,
    failed_criteria,
    merge,
    run_replica,
    units,
)
from tools.campaign.runner import CampaignOptions, run_case, run_local
from tools.common.records import ABSENT
from tools.common.replica import NO_SHIFT, StartShift
from tools.common.stop import Stop
from vbus.frame_time import frame_duration_ns

CRIT = Criteria()
# A short stop that passes: these tests are about the plant's start and the verdict.
SHORT = Stop(road="dry", speed_kmh=30.0)


def _case(period_ms: float = 10.0, stop: Stop = SHORT) -> Case:
    (case,) = grid([stop], [period_ms], [0.0])
    return case


def _first_frame_start_ns(log: Path, message: str) -> int:
    """When the log's first frame of ``message`` started on the bus [ns]: the log gives the
    end of its transmission (to the microsecond), less the time the frame holds the bus."""
    wanted = Codec().frame_id(message)
    with can.LogReader(str(log)) as reader:
        first = next(m for m in reader if m.arbitration_id == wanted)
    end_ns = round(first.timestamp * 1e6) * 1000
    return end_ns - frame_duration_ns(Frame(first.arbitration_id, bytes(first.data)))


def test_replica_k_starts_the_plant_k_over_n_of_the_period_after_the_pedal(tmp_path: Path) -> None:
    case = _case(10.0)
    unshifted = plant_config(case)
    firsts = []
    for k in range(4):
        replica = CaseReplica(case, index=k, count=4)
        assert replica.shift == StartShift(k * 2_500_000, k)  # 10 ms / 4, the seed k further
        assert replica.run_case == dataclasses.replace(case, seed=case.seed + k)
        shifted = replica.shift.apply(unshifted)
        phases = {f.name: getattr(shifted, f.name) for f in dataclasses.fields(shifted)
                  if f.name.endswith("_phase_ns")}  # fmt: skip
        assert phases and set(phases.values()) == {k * 2_500_000}
        assert shifted.accelerometer.seed == unshifted.accelerometer.seed + k
        assert shifted.driver == unshifted.driver  # the pedal stays at t = 0
        log = tmp_path / f"replica{k}.log"
        run_replica(replica, CRIT, str(log))
        firsts.append(_first_frame_start_ns(log, "WHEEL_SPEED"))
    assert CaseReplica(case, index=0, count=4).shift == NO_SHIFT
    # On the bus: replica k's first WHEEL_SPEED starts k/N of the period after the pedal (the
    # unshifted one at t = 0, ahead of the ECU's first status; the others on an idle bus).
    assert firsts == [0, 2_500_000, 5_000_000, 7_500_000]
    # A period N does not divide: the offset is rounded down to the nanosecond.
    assert CaseReplica(_case(10.0), index=1, count=3).shift.schedule_offset_ns == 3_333_333


def test_replica_zero_is_the_cases_own_run_row_and_log(tmp_path: Path) -> None:
    case = _case(20.0)
    single = run_case(case, CRIT, str(tmp_path / "single.log"))
    zero = run_replica(CaseReplica(case, index=0, count=4), CRIT, str(tmp_path / "zero.log"))
    assert zero == single
    assert (tmp_path / "zero.log").read_bytes() == (tmp_path / "single.log").read_bytes()
    # One replica: the case's own run.
    assert run_local([case], CRIT, options=CampaignOptions(replicas=1)) == [single]
    (row,) = run_local([case], CRIT, options=CampaignOptions(replicas=4))
    assert isinstance(row, JitterRow) and isinstance(row.replicas, ReplicaOutcome)
    # The row is replica 0's but for the verdict over all of them and the replicas' outcome.
    assert dataclasses.replace(row, passed=single.passed, replicas=ABSENT) == single
    outcome = row.replicas
    assert outcome.runs == 4 and [r.index for r in outcome.per_replica] == [0, 1, 2, 3]
    assert [r.start_offset_ns for r in outcome.per_replica] == [0, 5_000_000, 10_000_000,
                                                                15_000_000]  # fmt: skip
    assert [r.seed for r in outcome.per_replica] == [case.seed + k for k in range(4)]
    assert outcome.per_replica[0].lock_s == single.metrics.lock_s
    assert outcome.per_replica[0].distance_ratio == single.metrics.distance_ratio
    # The others are other runs: another start in the schedule, another stop.
    ratios = {r.distance_ratio for r in outcome.per_replica}
    assert len(ratios) > 1
    assert row.passed == (outcome.failed == 0) == all(r.passed for r in outcome.per_replica)


def _failing(row: JitterRow, *criteria: str) -> JitterRow:
    """``row`` with ``criteria`` failed (and so not passed)."""
    verdicts = dataclasses.replace(row.verdicts, **dict.fromkeys(criteria, "fail"))
    return dataclasses.replace(row, passed=False, verdicts=verdicts)


def test_a_case_passes_only_if_every_replica_passes() -> None:
    case = _case(10.0)
    ok = run_case(case, CRIT)
    assert isinstance(ok, JitterRow) and ok.passed
    lock, both = _failing(ok, "no_lock"), _failing(ok, "no_lock", "distance")
    refused = dataclasses.replace(ok, passed=False)  # not a pass, no criterion failed
    assert merge(case, [ok]) is ok
    passing = merge(case, [ok, ok, ok])
    assert passing.passed and isinstance(passing.replicas, ReplicaOutcome)
    assert (passing.replicas.failed, passing.replicas.failed_criteria) == (0, {})
    mixed = merge(case, [ok, lock, refused, both])
    assert not mixed.passed and isinstance(mixed.replicas, ReplicaOutcome)
    assert (mixed.verdicts, mixed.metrics) == (ok.verdicts, ok.metrics)  # replica 0's
    assert mixed.replicas.failed == 3
    assert mixed.replicas.failed_criteria == {"distance": 1, "no_lock": 2}
    each = mixed.replicas.per_replica
    assert [r.passed for r in each] == [True, False, False, False]
    assert [r.failed_criteria for r in each] == [[], ["no_lock"], [], ["distance", "no_lock"]]
    first_fails = merge(case, [lock, ok])
    assert not first_fails.passed and first_fails.verdicts.no_lock == "fail"
    with pytest.raises(ValueError, match="no replica rows"):
        merge(case, [])


def test_each_replica_is_a_unit_and_a_cases_row_comes_with_its_last_replica() -> None:
    cases = grid([SHORT], [10.0, 20.0], [0.0])
    assert units(cases, 1) == list(enumerate(cases))
    runs = units(cases, 3)
    assert [(i, u.case.key, u.index) for i, u in runs if isinstance(u, CaseReplica)] == [
        (i, c.key, k) for i, c in enumerate(cases) for k in range(3)
    ]
    assert [u.key for _, u in runs][:3] == [cases[0].key, f"{cases[0].key}_rep1of3",
                                            f"{cases[0].key}_rep2of3"]  # fmt: skip
    row = run_case(cases[0], CRIT)
    gather = Gather(3)
    assert gather.add(0, runs[2][1], row) is None and gather.add(0, runs[0][1], row) is None
    merged = gather.add(0, runs[1][1], row)  # the last of the case's three, in any order
    assert merged is not None and merged.replicas != ABSENT
    with pytest.raises(ValueError, match="out of range"):
        CaseReplica(cases[0], index=3, count=3)
    with pytest.raises(ValueError, match="at least 1"):
        units(cases, 0)
    (attack, *_) = attack_cases([SHORT], 1, kinds=["crc-flood"])
    assert units([attack], 1) == [(0, attack)]
    with pytest.raises(ValueError, match="attack case"):
        units([attack], 2)


def test_workers_give_the_rows_of_one_process_in_case_order() -> None:
    cases = grid([SHORT], [10.0, 20.0], [0.0, 1.0])
    alone = run_local(cases, CRIT, workers=1, options=CampaignOptions(replicas=2))
    seen: list[tuple[int, int]] = []
    pooled = run_local(
        cases,
        CRIT,
        2,
        CampaignOptions(progress=lambda done, total: seen.append((done, total)), replicas=2),
    )
    assert pooled == alone and [r.case.key for r in pooled] == [c.key for c in cases]
    assert seen == [(k, len(cases)) for k in range(1, len(cases) + 1)]  # cases, not replicas


def test_a_replica_judged_on_refused_statuses_says_so() -> None:
    """A replica that is no pass only because statuses were refused lists ``status_refused``
    among its failed criteria (the table's cell and the row's counts read that list)."""
    ok = run_case(_case(10.0), CRIT)
    assert isinstance(ok, JitterRow) and failed_criteria(ok) == []
    judged = dataclasses.replace(ok.verdicts, fault_entry="pass")  # a status criterion judged
    refused = dataclasses.replace(
        ok, verdicts=judged, metrics=dataclasses.replace(ok.metrics, status_refused=2)
    )
    assert failed_criteria(refused) == ["status_refused"]
    believed = dataclasses.replace(refused.metrics, status_refused=0)
    assert failed_criteria(dataclasses.replace(refused, metrics=believed)) == []
