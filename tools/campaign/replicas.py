"""Replicas of a jitter-suite case: the same case run N times, from N instants of the schedule.

One simulated run of a case is one draw of what a real car does not control: where the pedal
falls in the bus schedule, and the accelerometer's noise. A case near a criterion's threshold
passes in one draw and fails in the next (a frame some microseconds away cuts an RK4 step
elsewhere, and a locked time of 0.048 s becomes 0.196 s), so one run's PASS or FAIL says nothing
of how robust it is. ``brake-jitter --replicas N`` runs each case N times
(:class:`CaseReplica`) by the study's rule (:class:`tools.common.replica.StopReplica`):
replica k of N starts the plant's schedules k/N of the ``WHEEL_SPEED`` period after the pedal,
its accelerometer's noise seed and the case's seed k further. The case's seed fixes the bus's
draws, the fault's hits (when ``fault_rate`` < 1) and, with SecOC, the key, so all of these
move with it (a SecOC case without bus randomness moves mostly by its key); replica k of case
i has case i+k's seed, so the replicas differ from each other but are not independent draws.
The pedal, the fault window and the ECU stay as they are. Replica 0 is the case's own run:
``--replicas 1`` is the case's single run, row and log byte for byte.

The verdict (:func:`merge`): a case passes only if every replica passes. Its row keeps replica
0's verdicts and metrics and adds :class:`tools.campaign.records.ReplicaOutcome` (how many
replicas failed, which criteria how often, each replica's locked time and distance ratio).

For the runners (:mod:`tools.campaign.runner`) each replica is a unit of work (:func:`units`,
case by case); :class:`Gather` makes a case's row once its last replica is in, so the rows
still come in case order and a case some of whose replicas did not run has no row. Replica k
> 0 of case i logs to ``FILE-<i>-<key>_rep<k>of<N>.SUF``; replica 0 to the case's own file.

Simulated target only (:func:`check`): on a bus, in real time, where a stop starts in the
schedule is the wall clock's to decide, not ours to shift; the attack cases are judged on one
run each.
"""

from __future__ import annotations

import argparse
import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

from tools.campaign.attacks import AttackCase
from tools.campaign.cases import Case, run_sim
from tools.campaign.criteria import (
    Criteria,
    evaluate,
    fault_not_applied,
    judged_on_refused_status,
)
from tools.campaign.records import AttackRow, JitterRow, ReplicaOutcome, ReplicaRun
from tools.common.cli_args import int_range
from tools.common.replica import MAX_REPLICAS, StartShift, StopReplica

Row = JitterRow | AttackRow


@dataclass(frozen=True, slots=True)
class CaseReplica(StopReplica):
    """Replica ``index`` of ``count`` of ``case`` (module docstring); 0 is the case's own run.
    ``index`` and ``count`` are checked and read by :class:`tools.common.replica.StopReplica`."""

    case: Case

    @property
    def key(self) -> str:
        """The case's key (replica 0), else ``<key>_rep<k>of<N>``: its log file's name."""
        if self.index == 0:
            return self.case.key
        return self.replica_key(self.case.key)

    @property
    def shift(self) -> StartShift:
        """The plant's start: ``index``/``count`` of the ``WHEEL_SPEED`` period after the
        pedal, the accelerometer's seed ``index`` further."""
        return self.start_shift(self.case.perturbation.period_ns)

    @property
    def run_case(self) -> Case:
        """The case as this replica runs it: its seed (the bus's draws) ``index`` further, as
        the study seeds a replica's bus."""
        return dataclasses.replace(self.case, seed=self.bus_seed(self.case.seed))


def run_replica(replica: CaseReplica, criteria: Criteria, log_path: str | None = None) -> JitterRow:
    """Run ``replica`` in simulated time and judge it (its row as the case's would be)."""
    case = replica.run_case
    return evaluate(case, run_sim(case, log_path, replica.shift), criteria)


Unit = Case | AttackCase | CaseReplica
"""A runner's unit of work: a case (one run) or one replica of a case."""


def units(cases: Sequence[Case | AttackCase], count: int) -> list[tuple[int, Unit]]:
    """``(case index, unit)`` of every run ``cases`` take with ``count`` replicas each, case by
    case, replica by replica; ``count`` 1: the cases themselves.

    Raises
    ------
    ValueError
        ``count`` below 1, or above 1 with an attack case among ``cases``.
    """
    if count < 1:
        raise ValueError(f"replicas must be at least 1, got {count}")
    if count == 1:
        return list(enumerate(cases))
    out: list[tuple[int, Unit]] = []
    for i, case in enumerate(cases):
        if not isinstance(case, Case):
            raise ValueError(f"case {case.key}: an attack case is run once, not in replicas")
        out.extend((i, CaseReplica(case, index=k, count=count)) for k in range(count))
    return out


#: What makes a row no pass besides a failed criterion, after the criteria in
#: :func:`failed_criteria`'s lists.
NO_PASS_REASONS = ("status_refused", "fault_not_applied")


def failed_criteria(row: JitterRow) -> list[str]:
    """The criteria ``row`` failed, in verdict order, then ``status_refused`` if it was judged
    on statuses some of which were refused, and ``fault_not_applied`` if it is a fault case
    whose fault hit no frame (each never a pass:
    :func:`tools.campaign.criteria.judged_on_refused_status`,
    :func:`tools.campaign.criteria.fault_not_applied`)."""
    failed = [name for name, verdict in row.verdicts.to_json().items() if verdict == "fail"]
    if judged_on_refused_status(row.verdicts, row.metrics.status_refused):
        failed.append("status_refused")
    if fault_not_applied(row.case.perturbation.fault, row.metrics.faulted_frames):
        failed.append("fault_not_applied")
    return failed


def merge(case: Case, rows: Sequence[JitterRow]) -> JitterRow:
    """The row of ``case`` from the rows of its replicas (index order): replica 0's, passed
    only if every replica passed, with their :class:`ReplicaOutcome`; one row: that row.

    A replica can be no pass with no criterion failed: judged on statuses some of which were
    refused (:func:`tools.campaign.criteria.judged_on_refused_status`); :func:`failed_criteria`
    then names ``status_refused``.

    Raises
    ------
    ValueError
        No rows.
    """
    if not rows:
        raise ValueError(f"case {case.key}: no replica rows")
    if len(rows) == 1:
        return rows[0]
    count = len(rows)
    per_replica = []
    for k, row in enumerate(rows):
        per_replica.append(
            ReplicaRun(
                index=k,
                start_offset_ns=CaseReplica(case, index=k, count=count).shift.schedule_offset_ns,
                seed=row.case.seed,
                passed=row.passed,
                failed_criteria=failed_criteria(row),
                lock_s=row.metrics.lock_s,
                distance_ratio=row.metrics.distance_ratio,
            )
        )
    in_replicas = {  # in verdict order, as each row's verdicts, then the other reasons
        name: sum(name in r.failed_criteria for r in per_replica)
        for name in (*rows[0].verdicts.to_json(), *NO_PASS_REASONS)
    }
    outcome = ReplicaOutcome(
        runs=count,
        failed=sum(not r.passed for r in rows),
        failed_criteria={name: n for name, n in in_replicas.items() if n},
        per_replica=per_replica,
    )
    return dataclasses.replace(rows[0], passed=outcome.failed == 0, replicas=outcome)


class Gather:
    """The rows of a campaign's units, by case: :meth:`add` gives a case's row once the last
    of its ``count`` replicas is in (any order), :func:`merge`'d.

    Parameters
    ----------
    count
        Replicas per case (1: a unit's row is its case's).
    """

    def __init__(self, count: int) -> None:
        self._count = count
        self._parts: dict[int, dict[int, JitterRow]] = {}

    def add(self, case_index: int, unit: Unit, row: Row) -> Row | None:
        """``row`` of ``unit`` (of case ``case_index``) is in: the case's row if it was its
        last replica, else None."""
        if self._count == 1:
            return row
        assert isinstance(unit, CaseReplica) and isinstance(row, JitterRow)
        parts = self._parts.setdefault(case_index, {})
        parts[unit.index] = row
        if len(parts) < self._count:
            return None
        del self._parts[case_index]
        return merge(unit.case, [parts[k] for k in range(self._count)])


def add_argument(parser: argparse.ArgumentParser) -> None:
    """``--replicas N`` on ``parser`` (``brake-jitter``'s)."""
    parser.add_argument(
        "--replicas",
        type=int_range(1, MAX_REPLICAS),
        default=1,
        metavar="N",
        help="sim target: run each case N times, replica k of N with the plant's schedules "
        "started k/N of the WHEEL_SPEED period after the pedal and its seeds k further; a case "
        "passes only if every replica does (default 1: the case's single run)",
    )


def check(replicas: int, target: str, attacks: bool) -> None:
    """Refuse ``--replicas`` above 1 where it does not apply.

    Raises
    ------
    ValueError
        On the bus target, or with ``--attacks``.
    """
    if replicas > 1 and target == "bus":
        raise ValueError(
            "--replicas is for the sim target: on a bus, in real time, the start of a stop in "
            "the schedule is the wall clock's, not ours to shift (run the campaign again)"
        )
    if replicas > 1 and attacks:
        raise ValueError("--replicas is for the grid and --sample cases, not --attacks")
