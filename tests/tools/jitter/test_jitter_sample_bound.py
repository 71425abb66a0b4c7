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
def test_brake_jitter_refuses_a_sample_above_the_maximum_as_a_usage_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    monkeypatch.setattr(tools.campaign.runner, "run_case", _no_case_may_run)
    monkeypatch.setattr(jitter_cases, "Perturbation", _no_case_may_run)  # none drawn either
    out = tmp_path / "out"
    for n in (jitter_cases.MAX_SAMPLE_CASES + 1, 99_999_999_999):
        with pytest.raises(SystemExit) as exit_info:
            jitter.main(["--sample", str(n), "--no-figure", "--out", str(out)])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err.splitlines()
        assert err[0].startswith("usage: brake-jitter")
        assert err[-1] == (
            f"brake-jitter: error: argument --sample: must be from 1 to 10000, got '{n}'"
        )
    assert not out.exists()  # refused before anything is written


def test_a_sample_at_the_maximum_is_drawn_as_before() -> None:
    # The bound changes no sample it allows: the first cases of the largest sample are those of
    # a small one, drawn from the same seed.
    full = jitter_cases.sample(SCENARIOS, jitter_cases.MAX_SAMPLE_CASES, seed=7)
    assert len(full) == jitter_cases.MAX_SAMPLE_CASES
    assert full[:5] == jitter_cases.sample(SCENARIOS, 5, seed=7)
    assert len({c.key for c in full}) == len(full)
