"""Saving a campaign's finished rows as they come, at a bounded cost (:class:`SaveThrottle`)."""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from tools.campaign.records import AttackRow, JitterRow

Row = JitterRow | AttackRow
OnRow = Callable[[list[Row]], object]
"""Given the rows of the finished cases, in case order (the caller saves them)."""

SAVE_GAP_FACTOR = 19.0
"""After an ``on_row`` call that took d seconds, the next waits until this many times d have
passed (:class:`SaveThrottle`): saving takes at most a twentieth of the campaign's time however
large the file grows (the save is the parent's CPU time, taken from its workers on a small
host: at a tenth, 1000 cases ran 4 % slower), and a small file (the default grid's 72 rows,
90 kB: 5-10 ms a save) is still saved every few cases."""


class SaveThrottle:
    """The ``on_row`` of a campaign, throttled: called with every finished row (case order).

    Writing the whole file after every case costs as much as all the rows so far: with
    thousands of cases (``--sample``) the saves alone would outlast the campaign. So a save
    comes at the first finished case, then at the first one (or the first :meth:`idle` call:
    the runners call it each :data:`tools.campaign.runner.STOP_POLL_S` they wait) once
    :data:`SAVE_GAP_FACTOR` times the previous save's duration has passed, and always once
    the campaign ends (:meth:`flush`). A kill therefore loses at most the cases that finished
    in that gap and the next poll (and, in-process, until the next case finishes).

    Parameters
    ----------
    on_row
        The save, given the rows so far; None: nothing is saved.
    rows
        The campaign's rows by case index, None while unfinished (read at each save).
    clock
        Seconds, monotonic: when the next save is due.
    """

    def __init__(
        self,
        on_row: OnRow | None,
        rows: Sequence[Row | None],
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self._on_row, self._rows, self._clock = on_row, rows, clock
        self._due_s = -float("inf")
        self._unsaved = False

    def finished(self) -> None:
        """A case finished: save now if a save is due."""
        self._unsaved = True
        self.idle()

    def idle(self) -> None:
        """Save the cases finished since the last save if a save is due."""
        if self._unsaved and self._clock() >= self._due_s:
            self.flush()

    def flush(self) -> None:
        """Save the cases finished since the last save, due or not."""
        if not self._unsaved or self._on_row is None:
            return
        start_s = self._clock()
        self._on_row([r for r in self._rows if r is not None])
        end_s = self._clock()
        self._due_s = end_s + SAVE_GAP_FACTOR * (end_s - start_s)
        self._unsaved = False
