"""The frame logs of a ``brake-jitter --log`` campaign, as the files on disk say.

A case's runs log to :func:`tools.campaign.cases.case_log_path` (a replica to its own name:
:mod:`tools.campaign.replicas`). Which of them a campaign wrote is read from the files, not
from its rows: a stop or an error leaves logs of runs whose case has no row (the replicas of
the case under way, the bus target's case the signal interrupted, logged up to the stop), and
a worker ended at the stop may have written its run's log whole or in part. A file at one of
the names before the campaign (an earlier campaign's) counts only if this one wrote it again.
With ``--dask`` the workers write on their own hosts: what is counted is what this host sees
at those paths (all of it on a file system the cluster shares).
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from tools.campaign.attacks import AttackCase
from tools.campaign.cases import Case, case_log_path
from tools.campaign.replicas import units

_Identity = tuple[int, int, int, int, int]


def _identity(path: str) -> _Identity | None:
    """What tells a file at ``path`` from the one there before (None: no file)."""
    try:
        status = os.stat(path)
    except OSError:
        return None
    return (status.st_dev, status.st_ino, status.st_size, status.st_mtime_ns, status.st_ctime_ns)


class CampaignLogs:
    """The log files of ``cases`` run ``replicas`` times each, to the ``template`` of
    ``--log``, as they are when this is made (call it before the first case)."""

    def __init__(self, template: str, cases: Sequence[Case | AttackCase], replicas: int) -> None:
        self._cases = cases
        self._paths = [(i, case_log_path(template, i, unit)) for i, unit in units(cases, replicas)]
        self._before = {path: _identity(path) for _, path in self._paths}

    def written(self) -> list[tuple[int, str]]:
        """``(case index, path)`` of each log file written since this was made, in campaign
        order."""
        out = []
        for i, path in self._paths:
            now = _identity(path)
            if now is not None and now != self._before[path]:
                out.append((i, path))
        return out

    def line(self, finished_keys: set[str]) -> str | None:
        """The stderr line that counts the logs written (None: none was): how many, the first,
        and how many of them are of a case with no row (not in ``finished_keys``)."""
        written = self.written()
        if not written:
            return None
        unfinished = sum(self._cases[i].key not in finished_keys for i, _ in written)
        of_unfinished = (
            f" ({unfinished} of a case with no row: not finished when the campaign ended)"
            if unfinished
            else ""
        )
        return f"brake-jitter: {len(written)} log file(s){of_unfinished}, the first {written[0][1]}"
