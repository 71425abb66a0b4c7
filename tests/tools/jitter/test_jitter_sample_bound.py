"""``brake-jitter --sample N`` has a stated maximum: N above
:data:`tools.campaign.cases.MAX_SAMPLE_CASES` is refused at once, before a case is drawn, run or
written (drawing an unbounded N ran for minutes, ignoring stop signals, and filled the memory);
N up to it draws the very cases it always did."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

import tools.campaign.runner
from tools.campaign import cases as jitter_cases
from tools.common.stop import Stop
from tools.jitter import cli as jitter

SCENARIOS = [Stop(road="dry", speed_kmh=50.0), Stop(road="icy", speed_kmh=80.0)]


def _no_case_may_run(*args: Any, **kwargs: Any) -> Any:
    raise AssertionError("a case ran")


@pytest.mark.timeout(20)
def test_a_sample_above_the_maximum_is_refused_before_any_case_is_drawn(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    drawn = []
    real_perturbation = jitter_cases.Perturbation

    def counted(*args: Any, **kwargs: Any) -> Any:
        drawn.append(1)
        return real_perturbation(*args, **kwargs)

    monkeypatch.setattr(jitter_cases, "Perturbation", counted)
    for n in (jitter_cases.MAX_SAMPLE_CASES + 1, 99_999_999_999):
        with pytest.raises(ValueError, match=f"{n} cases.*at most 10000"):
            jitter_cases.sample(SCENARIOS, n, seed=1)
    assert not drawn


@pytest.mark.timeout(20)
def test_brake_jitter_refuses_a_sample_above_the_maximum_with_one_error_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(tools.campaign.runner, "run_case", _no_case_may_run)
    out = tmp_path / "out"
    n = jitter_cases.MAX_SAMPLE_CASES + 1
    try:
        code = jitter.main(["--sample", str(n), "--no-figure", "--out", str(out)])
    except SystemExit as exc:  # where the tool's check makes it argparse's usage error
        code = exc.code
    assert code in (1, 2)  # exit 1: the error line alone; 2: after the usage
    err = capsys.readouterr().err
    (line,) = [x for x in err.splitlines() if "error:" in x]
    assert line.startswith(f"brake-jitter: error: a sample of {n} cases")
    assert "at most 10000" in line
    assert not out.exists()  # refused before anything is written


def test_a_sample_at_the_maximum_is_drawn_as_before() -> None:
    # The bound changes no sample it allows: the first cases of the largest sample are those of
    # a small one, drawn from the same seed.
    full = jitter_cases.sample(SCENARIOS, jitter_cases.MAX_SAMPLE_CASES, seed=7)
    assert len(full) == jitter_cases.MAX_SAMPLE_CASES
    assert full[:5] == jitter_cases.sample(SCENARIOS, 5, seed=7)
    assert len({c.key for c in full}) == len(full)
