"""``results.json`` of ``brake-jitter``: the campaign and its judged cases.

The rows are :class:`tools.campaign.records.JitterRow` (grid or sample cases) or
:class:`tools.campaign.records.AttackRow` (``--attacks``); records: :mod:`tools.common.records`.
"""

from __future__ import annotations

from dataclasses import dataclass

from tools.campaign.criteria import Criteria
from tools.campaign.records import AttackRow, JitterRow
from tools.common.records import ABSENT, Absent, Record

#: ``JitterResults.stopped_by`` of the file saved while the campaign runs, as cases finish.
RUNNING = "running"
#: ``JitterResults.stopped_by`` of a campaign that an exception ended (``JitterResults.error``).
ERROR = "error"
#: ``JitterResults.stopped_by`` of a campaign whose local workers kept dying
#: (:class:`tools.campaign.runner.WorkerLostError`).
WORKER_LOST = "worker lost"


@dataclass(frozen=True, slots=True)
class JitterResults(Record):
    """A ``brake-jitter`` campaign: its settings and one row per case that ran, in case order."""

    target: str  #: sim (our ECU in simulated time) or bus (an ECU on a python-can bus)
    seed: int  #: --seed: the seed the cases' seeds derive from
    criteria: Criteria  #: the pass/fail thresholds the cases were judged by
    cases_requested: int  #: cases the flags describe
    cases_run: int  #: cases that ran (fewer than requested: the campaign was stopped)
    #: the signal (or 'request') that stopped the campaign, 'worker lost' (its local workers
    #: kept dying), 'bus gone' (bus target: every receive failed), 'error' (an exception ended
    #: it: see error) or 'running' (the file as saved while cases finish; a file that still
    #: says so was cut short by a kill); null: it ran to the end
    stopped_by: str | None
    #: one row per case run: JitterRow (grid, sample) or AttackRow (--attacks)
    cases: list[JitterRow | AttackRow]
    #: stopped_by 'error' or 'worker lost': the error that ended the campaign, as its error:
    #: line gave it; absent otherwise
    error: str | Absent = ABSENT
