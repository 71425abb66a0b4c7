"""``brake-jitter --out DIR``'s ``results.json``: written whole (atomically) at the end of the
campaign and after every case as it finishes (:meth:`ResultsFile.save_running`), so that a
campaign killed at any moment (SIGKILL, the OOM killer, a power cut after the rename) leaves
the cases it finished. On the bus target every case is saved (it lasts seconds of wall
clock); on the simulated target, whose cases can come by the hundred a second, the saves are
kept to a twentieth of the campaign's time
(:class:`tools.campaign.save_throttle.SaveThrottle`: a kill loses at most the cases that
finished in the last 19 save durations and a poll)."""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from tools.campaign.criteria import Criteria
from tools.campaign.records import AttackRow, JitterRow
from tools.common.records import ABSENT, write_json
from tools.jitter.records import RUNNING, JitterResults

Row = JitterRow | AttackRow


class ResultsFile:
    """``DIR/results.json`` of one campaign (its settings fixed, its rows given each time).

    Parameters
    ----------
    out
        The ``--out`` directory (made when first written).
    target, seed, criteria, cases_requested
        :class:`tools.jitter.records.JitterResults`'s fields of the campaign.
    """

    def __init__(
        self, out: Path, target: str, seed: int, criteria: Criteria, cases_requested: int
    ) -> None:
        self.path = out / "results.json"
        self._fields = (target, seed, criteria, cases_requested)
        self._warned = False
        #: The cases in this campaign's last save that reached the file (None: none did).
        self.saved_cases: int | None = None

    def write(self, rows: Sequence[Row], stopped_by: str | None, error: str | None = None) -> None:
        """Replace the file with ``rows``, ``stopped_by`` and the ``error`` that ended the
        campaign (None: none, the key left out) (``OSError`` if it cannot be)."""
        target, seed, criteria, requested = self._fields
        self.path.parent.mkdir(parents=True, exist_ok=True)
        doc = JitterResults(
            target=target,
            seed=seed,
            criteria=criteria,
            # A reader of the file alone must see that cases are missing, and why.
            cases_requested=requested,
            cases_run=len(rows),
            stopped_by=stopped_by,
            cases=list(rows),
            error=ABSENT if error is None else error,
        )
        write_json(self.path, doc)

    def unsaved(self, exc: OSError) -> str:
        """The final write failed with ``exc``: why, and what the file holds instead."""
        why = exc.strerror or str(exc)  # (not the temporary file's name the OSError carries)
        held = (
            "no save of this campaign reached it"
            if self.saved_cases is None
            else f'it holds this campaign\'s save after {self.saved_cases} case(s) ("stopped_by": '
            f'"{RUNNING}"), not the end'
        )
        return f"{self.path}: not saved ({why}); {held}"

    def save_running(self, rows: Sequence[Row]) -> None:
        """The file after a finished case, ``stopped_by`` :data:`RUNNING`. A save that fails
        (a full disk) is one warning and the campaign goes on: the final write is tried anyway
        and its failure is the error."""
        try:
            self.write(rows, RUNNING)
            self.saved_cases = len(rows)
        except OSError as exc:
            if not self._warned:
                self._warned = True
                print(
                    f"brake-jitter: warning: {self.path}: cannot save the finished cases "
                    f"({exc.strerror or exc}); trying again after the next one",
                    file=sys.stderr,
                )
