"""brake-jitter saves the finished cases while a simulated campaign runs, throttled.

A campaign killed outright (SIGKILL, the OOM killer, a power cut) runs no ``finally``: before,
the simulated target wrote ``results.json`` only after its last case, and such a kill lost
every finished case. The process-level kill is in ``test_jitter_workers.py``; here the
throttle (with a clock of the test's own), the rows each save is given, the command line's
wiring, and a save that fails.
"""

from __future__ import annotations

import errno
import itertools
import json
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.jitter_saves import saved_documents
from tests.helpers.results_docs import check_output
from tools.campaign import save_throttle
from tools.campaign.cases import sample
from tools.campaign.criteria import Criteria
from tools.campaign.runner import CampaignOptions, run_local
from tools.campaign.save_throttle import SaveThrottle
from tools.common.stop import Stop
from tools.jitter import cli as jitter
from tools.jitter import output
from tools.jitter.records import RUNNING, JitterResults

SHORT = [Stop(road="dry", speed_kmh=20.0)]
# Three cases that pass (exit 0 unless the campaign went wrong).
GRID = ["--roads", "dry", "--speeds", "60", "--periods", "10", "--jitters", "0,1,2",
        "--faults", "", "--no-figure"]  # fmt: skip


class FakeClock:
    """Seconds that pass only when the test (or a save, :attr:`save_s`) says so."""

    def __init__(self) -> None:
        self.now_s = 100.0

    def __call__(self) -> float:
        return self.now_s


class Saves:
    """An ``on_row`` that records the rows it was given and takes ``save_s`` of ``clock``."""

    def __init__(self, clock: FakeClock, save_s: float) -> None:
        self.clock, self.save_s = clock, save_s
        self.given: list[list[Any]] = []

    def __call__(self, rows: list[Any]) -> None:
        self.given.append(list(rows))
        self.clock.now_s += self.save_s


class Campaign:
    """A :class:`SaveThrottle` over ``cases`` row slots on a :class:`FakeClock`, whose saves
    (:class:`Saves`) take ``save_s``; :meth:`finish` is a case finishing."""

    def __init__(self, cases: int, save_s: float) -> None:
        self.clock = FakeClock()
        self.saves = Saves(self.clock, save_s)
        self.rows: list[str | None] = [None] * cases
        self.throttle = SaveThrottle(self.saves, self.rows, self.clock)  # type: ignore[arg-type]

    def finish(self, index: int) -> None:
        """Case ``index`` finishes: its row ``c<index>`` is set, and the throttle told."""
        self.rows[index] = f"c{index}"
        self.throttle.finished()


def test_a_save_waits_19_times_its_own_duration_and_none_is_lost() -> None:
    run = Campaign(5, save_s=0.5)
    clock, saves, throttle = run.clock, run.saves, run.throttle
    run.finish(2)  # the first finished case is saved at once
    assert saves.given == [["c2"]]
    due_s = clock.now_s + save_throttle.SAVE_GAP_FACTOR * 0.5  # 9.5 s after that 0.5 s save ended
    clock.now_s = due_s - 0.01
    run.finish(0)
    throttle.idle()
    assert saves.given == [["c2"]]  # not yet due: the save's cost stays a twentieth of the time
    clock.now_s = due_s
    throttle.idle()  # due, and c0 unsaved: saved at the next poll, no case need finish
    assert saves.given == [["c2"], ["c0", "c2"]]  # in case order, not in finishing order
    clock.now_s += 1000.0
    throttle.idle()  # nothing finished since: nothing to save
    throttle.flush()
    assert len(saves.given) == 2
    run.finish(4)  # long since due
    run.finish(1)  # 9.5 s have not passed
    throttle.flush()  # the campaign's end: the last rows whether due or not
    assert saves.given[2:] == [["c0", "c2", "c4"], ["c0", "c1", "c2", "c4"]]


def test_a_slower_save_spaces_the_next_ones_out_more() -> None:
    # The gap follows the last save's cost: a file grown 10 times larger waits 10 times longer.
    # (Durations in binary fractions: the clock's sums are exact.)
    run = Campaign(4, save_s=0.0625)
    clock, saves = run.clock, run.saves
    run.finish(0)
    saves.save_s = 0.625
    clock.now_s += save_throttle.SAVE_GAP_FACTOR * 0.0625
    run.finish(1)
    assert len(saves.given) == 2
    clock.now_s += save_throttle.SAVE_GAP_FACTOR * 0.0625
    run.finish(2)
    assert len(saves.given) == 2  # the 0.625 s save asks for 11.875 s
    clock.now_s += save_throttle.SAVE_GAP_FACTOR * (0.625 - 0.0625)
    run.throttle.idle()
    assert saves.given[-1] == ["c0", "c1", "c2"]


def test_without_a_save_the_throttle_does_nothing() -> None:
    throttle = SaveThrottle(None, ["row"])
    throttle.finished()
    throttle.flush()  # no error: on_row None is a campaign without --out


@pytest.mark.parametrize("workers", [1, 2])
def test_run_local_gives_every_finished_row_in_case_order(
    workers: int, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr(save_throttle, "SAVE_GAP_FACTOR", 0.0)  # every finished case saved
    cases = sample(SHORT, 5, seed=3)
    given: list[list[str]] = []
    rows = run_local(
        cases,
        Criteria(),
        workers,
        CampaignOptions(on_row=lambda r: given.append([x.case.key for x in r])),
    )
    keys = [c.key for c in cases]
    assert [r.case.key for r in rows] == keys
    assert [len(g) for g in given] == [1, 2, 3, 4, 5]
    for saved in given:  # each save: finished cases, in case order (a pool finishes any order)
        assert saved == [k for k in keys if k in saved]
    for before, after in itertools.pairwise(given):
        assert set(before) < set(after)


@pytest.mark.parametrize("workers", ["1", "2"])
def test_a_simulated_campaign_is_saved_as_its_cases_finish(
    workers: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # The simulated target saves results.json as each case finishes, not at the end only.
    saved = saved_documents(monkeypatch)
    assert jitter.main([*GRID, "--workers", workers, "--out", str(tmp_path)]) == 0
    final = check_output("jitter", tmp_path / "results.json")
    assert isinstance(final, JitterResults) and final.stopped_by is None
    keys = [row.case.key for row in final.cases]
    assert [doc["cases_run"] for doc in saved] == [1, 2, 3]
    for doc in saved:
        assert doc["stopped_by"] == RUNNING and doc["cases_requested"] == 3
        got = [row["key"] for row in doc["cases"]]
        assert got == [k for k in keys if k in got]
    # The last save held every row the final file holds, only the end differs.
    assert saved[-1]["cases"] == json.loads((tmp_path / "results.json").read_text())["cases"]


def test_a_save_that_fails_is_one_warning_and_the_campaign_goes_on(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = output.write_json
    tried: list[str | None] = []

    def full_disk(path: Path, doc: JitterResults) -> None:
        tried.append(doc.stopped_by)
        if doc.stopped_by == RUNNING:
            raise OSError(errno.ENOSPC, "No space left on device")
        real(path, doc)

    monkeypatch.setattr(output, "write_json", full_disk)
    monkeypatch.setattr(save_throttle, "SAVE_GAP_FACTOR", 0.0)
    assert jitter.main([*GRID, "--out", str(tmp_path)]) == 0
    warnings = [line for line in capsys.readouterr().err.splitlines() if "warning" in line]
    assert warnings == [
        f"brake-jitter: warning: {tmp_path / 'results.json'}: cannot save the finished cases "
        "(No space left on device); trying again after the next one"
    ]
    assert tried == [RUNNING, RUNNING, RUNNING, None]  # each case tried, then the final file
    final = check_output("jitter", tmp_path / "results.json")
    assert isinstance(final, JitterResults) and final.cases_run == 3
