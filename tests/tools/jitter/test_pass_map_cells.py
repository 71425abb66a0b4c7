"""passmap.png: a cell that a failed case falls in is red, whatever else falls in it; with
replicas, one that failed in some of its runs only is orange, and failed cells read k/N.

Two cases of one scenario with the same period and jitter (a ``--sample`` draw rounds them to
0.1 and 0.01 ms: seed 1's 1000 cases hold such a pair), the first judged failed: the map drew
the last case's colour over the first's, green over red.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import matplotlib.axes
import matplotlib.figure
import pytest

from tools.campaign.cases import Case, Perturbation, run_sim
from tools.campaign.criteria import Criteria, evaluate
from tools.campaign.records import JitterRow, ReplicaOutcome
from tools.common.stop import Stop
from tools.jitter import cli as jitter_cli
from tools.jitter import report
from tools.jitter.report import pass_map


def _scattered(monkeypatch: pytest.MonkeyPatch, keyword: str) -> list[Any]:
    """The ``keyword`` argument (``c`` the colour, ``s`` the size) of every square drawn."""
    seen: list[Any] = []
    real_scatter = matplotlib.axes.Axes.scatter

    def scatter(self: matplotlib.axes.Axes, *args: Any, **kwargs: Any) -> Any:
        seen.append(kwargs.get(keyword))
        return real_scatter(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "scatter", scatter)
    return seen


def test_a_failed_case_is_not_painted_over(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stop, timing = Stop(road="dry", speed_kmh=50.0), Perturbation(period_ms=10.0, jitter_ms=1.0)
    first, second = Case("a", stop, timing, 1), Case("b", stop, timing, 2)
    # The same run judged against a stop no car makes (1.0 × the closed-form limit) fails.
    failed = evaluate(first, run_sim(first), Criteria(distance_factor=1.0))
    passed = evaluate(second, run_sim(second), Criteria())
    assert (failed.passed, passed.passed) == (False, True)
    colours = _scattered(monkeypatch, "c")
    assert pass_map([failed, passed], tmp_path / "passmap.png")
    assert colours == ["tab:red"]


def _replicated(row: JitterRow, runs: int, failed: int) -> JitterRow:
    """``row`` as a case of ``runs`` replicas of which ``failed`` failed (the map reads only
    the counts)."""
    outcome = ReplicaOutcome(
        runs=runs, failed=failed, failed_criteria={"distance": failed} if failed else {},
        per_replica=[],
    )  # fmt: skip
    return dataclasses.replace(row, replicas=outcome, passed=failed == 0)


def _drawn(monkeypatch: pytest.MonkeyPatch) -> tuple[list[Any], list[str]]:
    """The colours of the squares and the texts drawn into the pass map."""
    colours = _scattered(monkeypatch, "c")
    texts: list[str] = []
    real_annotate = matplotlib.axes.Axes.annotate

    def annotate(self: matplotlib.axes.Axes, text: str, *args: Any, **kwargs: Any) -> Any:
        texts.append(text)
        return real_annotate(self, text, *args, **kwargs)

    monkeypatch.setattr(matplotlib.axes.Axes, "annotate", annotate)
    return colours, texts


def test_replicas_that_disagree_are_their_own_colour_with_k_of_n(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    stop = Stop(road="dry", speed_kmh=50.0)
    row = evaluate(
        Case("a", stop, Perturbation(period_ms=10.0), 1),
        run_sim(Case("a", stop, Perturbation(period_ms=10.0), 1)),
        Criteria(),
    )

    # One cell per (period, jitter): the map reads the cell from the case's perturbation.
    def at(jitter_ms: float, runs: int, failed: int) -> JitterRow:
        moved = dataclasses.replace(
            row.case, perturbation=dataclasses.replace(row.case.perturbation, jitter_ms=jitter_ms)
        )
        return _replicated(dataclasses.replace(row, case=moved), runs, failed)

    rows = [at(0.0, 4, 0), at(1.0, 4, 2), at(2.0, 4, 4), at(3.0, 4, 0), at(3.0, 4, 4)]
    colours, texts = _drawn(monkeypatch)
    assert pass_map(rows, tmp_path / "passmap.png")
    # passed in all four; failed in two of four (orange); failed in all four (red); a cell two
    # cases fall in, one of them failed in every replica (red over green, its runs summed).
    assert colours == ["tab:green", "tab:orange", "tab:red", "tab:red"]
    assert texts == ["2/4", "4/4", "4/8"]


def test_a_map_of_single_runs_has_no_text(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    stop = Stop(road="dry", speed_kmh=50.0)
    case = Case("a", stop, Perturbation(period_ms=10.0), 1)
    failed = evaluate(case, run_sim(case), Criteria(distance_factor=1.0))
    colours, texts = _drawn(monkeypatch)
    assert pass_map([failed], tmp_path / "passmap.png")
    assert (colours, texts) == (["tab:red"], [])


def test_the_legend_of_a_one_panel_map_with_replicas_fits_the_figure(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The title is the map's only legend of orange and k/N: on one panel (3.2 inches wide: one
    road, one speed) it was one line of 8 pt text twice that wide, cut off at both sides."""
    stop = Stop(road="dry", speed_kmh=50.0)
    case = Case("a", stop, Perturbation(period_ms=10.0), 1)
    row = _replicated(evaluate(case, run_sim(case), Criteria()), 4, 2)
    extents: list[tuple[float, float, float]] = []
    real_savefig = matplotlib.figure.Figure.savefig

    def savefig(self: matplotlib.figure.Figure, *args: Any, **kwargs: Any) -> Any:
        (title,) = [t for t in self.texts if t.get_text() == self.get_suptitle()]
        box = title.get_window_extent()  # as laid out, in pixels
        extents.append((box.x0, box.x1, self.bbox.width))
        return real_savefig(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    assert pass_map([row], tmp_path / "passmap.png")
    ((left, right, width),) = extents
    assert 0 <= left < right <= width


def test_a_label_of_many_replicas_fits_its_square(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """At 6 pt "37/100" and "100/100" were wider than the square they label."""
    stop = Stop(road="dry", speed_kmh=50.0)
    case = Case("a", stop, Perturbation(period_ms=10.0), 1)
    row = evaluate(case, run_sim(case), Criteria())
    moved = dataclasses.replace(
        row.case, perturbation=dataclasses.replace(row.case.perturbation, jitter_ms=2.0)
    )
    rows = [
        _replicated(row, 4, 2),
        _replicated(row, 100, 37),  # the same cell: 39/104
        _replicated(dataclasses.replace(row, case=moved), 100, 100),
    ]
    widths: list[tuple[str, float, float]] = []
    real_savefig = matplotlib.figure.Figure.savefig

    def savefig(self: matplotlib.figure.Figure, *args: Any, **kwargs: Any) -> Any:
        side_px = math.sqrt(report._SQUARE_PT2) * self.dpi / 72  # points to pixels
        for ax in self.axes:
            for text in ax.texts:
                widths.append((text.get_text(), text.get_window_extent().width, side_px))
        return real_savefig(self, *args, **kwargs)

    monkeypatch.setattr(matplotlib.figure.Figure, "savefig", savefig)
    assert pass_map(rows, tmp_path / "passmap.png")
    assert [w[0] for w in widths] == ["39/104", "100/100"]
    for label, width, side in widths:
        assert 0 < width <= side, (label, width, side)


def test_a_failed_square_is_drawn_over_the_passed_ones_it_overlaps(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """``--sample`` draws periods and jitters off the grid: squares of near cells overlap, and
    one drawn later covers the one before. A failed case's square, drawn first (its row came
    first), was painted over by its passing neighbours' squares. The squares are drawn green,
    then orange, then red, whatever the order of the rows."""
    stop = Stop(road="dry", speed_kmh=50.0)
    case = Case("a", stop, Perturbation(period_ms=10.0, jitter_ms=1.0), 1)
    run = run_sim(case)
    failed = evaluate(case, run, Criteria(distance_factor=1.0))
    passed = evaluate(case, run, Criteria())

    def at(row: JitterRow, period_ms: float) -> JitterRow:
        moved = dataclasses.replace(row.case.perturbation, period_ms=period_ms)
        return dataclasses.replace(row, case=dataclasses.replace(row.case, perturbation=moved))

    half_failed = _replicated(at(passed, 10.2), 4, 2)
    rows = [at(failed, 10.0), at(passed, 10.1), half_failed, at(passed, 9.9)]
    colours, _ = _drawn(monkeypatch)
    assert pass_map(rows, tmp_path / "passmap.png")
    assert colours == ["tab:green", "tab:green", "tab:orange", "tab:red"]


def test_a_sampled_campaigns_cells_get_smaller_squares(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A grid campaign's cells are the large squares, also where the grid has holes (a
    campaign stopped part way); a ``--sample`` campaign's, drawn anywhere, the smaller ones."""
    stop = Stop(road="dry", speed_kmh=50.0)
    case = Case("a", stop, Perturbation(period_ms=10.0, jitter_ms=1.0), 1)
    row = evaluate(case, run_sim(case), Criteria())

    def at(period_ms: float, jitter_ms: float) -> JitterRow:
        moved = dataclasses.replace(row.case.perturbation, period_ms=period_ms, jitter_ms=jitter_ms)
        return dataclasses.replace(row, case=dataclasses.replace(row.case, perturbation=moved))

    sizes = _scattered(monkeypatch, "s")
    grid = [at(p, j) for p in (5.0, 10.0) for j in (0.0, 1.0)][:3]  # one cell not run
    assert pass_map(grid, tmp_path / "grid.png")
    assert sizes == [report._SQUARE_PT2] * 3
    sizes.clear()
    sampled = [at(10.0, 1.0), at(10.3, 1.2), at(4.1, 0.3)]
    assert pass_map(sampled, tmp_path / "sampled.png", sampled=True)
    assert sizes == [report._SAMPLED_SQUARE_PT2] * 3 and report._SAMPLED_SQUARE_PT2 < 220.0


@pytest.mark.parametrize(("flags", "sampled"), [(["--sample", "2"], True), ([], False)])
def test_brake_jitter_says_whether_its_map_is_of_a_sample(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, flags: list[str], sampled: bool
) -> None:
    seen: list[bool] = []
    real_pass_map = report.pass_map

    def recorded(rows: Any, path: Path, *, sampled: bool = False) -> bool:
        seen.append(sampled)
        return real_pass_map(rows, path, sampled=sampled)

    monkeypatch.setattr(jitter_cli, "pass_map", recorded)
    grid = [] if sampled else ["--periods", "10", "--jitters", "0"]
    argv = ["--roads", "dry", "--speeds", "50", "--faults", "", *grid, *flags]
    jitter_cli.main([*argv, "--out", str(tmp_path / "out")])
    assert seen == [sampled]
