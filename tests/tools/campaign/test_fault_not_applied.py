"""A fault case whose stop ends before its fault window tested nothing of the fault: it is never
a pass (it read PASS, its fault criteria n/a, ``faulted_frames`` 0, among "k/k cases passed"),
and the row and the table say why. And a replica that is no pass for a reason other than a
failed criterion is counted under that reason in its case's replica outcome."""

from __future__ import annotations

import dataclasses

from tools.campaign.cases import grid
from tools.campaign.criteria import Criteria
from tools.campaign.records import JitterRow, ReplicaOutcome
from tools.campaign.replicas import failed_criteria, merge
from tools.campaign.runner import run_case
from tools.common.stop import Stop
from tools.jitter.report import summary

# From 10 km/h on dry the car is at 4 km/h in about 0.3 s, before the default fault window
# [0.5, 0.7) s; its distance ratio (about 1.7, the last km/h weigh much) passes at 2.
SLOW = Stop(road="dry", speed_kmh=10.0)
LENIENT = Criteria(distance_factor=2.0)


def test_a_fault_case_whose_fault_hit_no_frame_is_no_pass() -> None:
    clean, crc = grid([SLOW], [10.0], [0.0], faults=["crc"])
    clean_row, crc_row = (run_case(c, LENIENT) for c in (clean, crc))
    assert isinstance(clean_row, JitterRow) and isinstance(crc_row, JitterRow)
    assert clean_row.passed  # the same stop without a fault passes at this allowance
    assert crc_row.metrics.faulted_frames == 0
    assert all(v in ("pass", "n/a") for v in crc_row.verdicts.to_json().values())
    assert not crc_row.passed
    assert failed_criteria(crc_row) == ["fault_not_applied"]
    table = summary([clean_row, crc_row])
    assert "1/2 cases passed" in table
    assert "fault_not_applied: not a pass: the stop ended before the fault window" in table


def test_a_fault_case_whose_fault_hit_is_judged_as_before() -> None:
    (_, crc) = grid([Stop(road="dry", speed_kmh=50.0)], [10.0], [0.0], faults=["crc"])
    row = run_case(crc, Criteria())
    assert isinstance(row, JitterRow) and row.metrics.faulted_frames > 0
    assert "fault_not_applied" not in failed_criteria(row)
    assert row.passed == all(v != "fail" for v in row.verdicts.to_json().values())


def test_replica_outcomes_count_the_reasons_that_are_no_criterion() -> None:
    # One replica judged on refused statuses, one clean: "fails 1/2" names status_refused
    # (its count was left out: the table's failed cell was empty for a case failing 1 of 2).
    (case,) = grid([Stop(road="dry", speed_kmh=30.0)], [10.0], [0.0])
    ok = run_case(case, Criteria())
    assert isinstance(ok, JitterRow) and ok.passed
    judged = dataclasses.replace(ok.verdicts, fault_entry="pass")
    refused = dataclasses.replace(
        ok,
        passed=False,
        verdicts=judged,
        metrics=dataclasses.replace(ok.metrics, status_refused=2),
    )
    outcome = merge(case, [refused, ok]).replicas
    assert isinstance(outcome, ReplicaOutcome) and outcome.failed == 1
    assert outcome.failed_criteria == {"status_refused": 1}
