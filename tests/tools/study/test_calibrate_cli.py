"""``python -m tools.study.calibrate``'s command line: --help and a typo never start the search.

The search is 132 stops, minutes of both cores: a flag it does not know must be the usual
usage error, not silently ignored at that price.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.helpers.cli import usage_error_lines
from tools.study import calibrate

DESIGN = Path(__file__).resolve().parents[3] / "docs" / "DESIGN.md"


def _no_search(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(*args: object, **kwargs: object) -> None:
        raise AssertionError("the grid search started")

    monkeypatch.setattr(calibrate, "ProcessPoolExecutor", refuse)


def test_help_prints_usage_and_runs_nothing(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _no_search(monkeypatch)
    with pytest.raises(SystemExit) as exc:
        calibrate.main(["--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert out.startswith("usage: python -m tools.study.calibrate")


def test_an_unknown_flag_is_a_usage_error_and_runs_nothing(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    _no_search(monkeypatch)
    lines = usage_error_lines(capsys, calibrate.main, ["--workers", "4"])
    assert (
        lines[-1] == "python -m tools.study.calibrate: error: unrecognized arguments: --workers 4"
    )


def test_the_design_counts_the_stops_of_the_grid() -> None:
    # docs/DESIGN.md, "Baselines calibrated per actuator": "(N stops, about 4 minutes ...)".
    text = " ".join(DESIGN.read_text(encoding="utf-8").split())
    quoted = re.search(r"python -m tools\.study\.calibrate`? \((\d+) stops", text)
    assert quoted is not None
    jobs = calibrate.grid_jobs()
    assert len(jobs) == int(quoted.group(1))
    assert {job[3] for job in jobs} == set(calibrate.ROADS)
