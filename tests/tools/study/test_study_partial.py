"""A simulated study cut short keeps what it finished: a partial results.json, marked.

A stop signal or one run's error used to end brake-study with nothing written but the logs:
the finished runs of a long study were lost. Now results.json holds them, with
``stopped_by`` (the signal, or ``"error"`` and ``error``) and ``runs_not_run``; report.md
says the study is partial and draws no verdict; the exit code is as before (128 + the
signal; 1 for the error). A complete study writes none of these keys.
"""

from __future__ import annotations

import errno
import json
from pathlib import Path
from typing import Any

import pytest

import tools.campaign.runner as campaign_runner
from tests.helpers.results_docs import check_output
from tools.study import cli as study
from tools.study import matrix
from tools.study.records import StudyResults
from tools.study.rows import execute

FINISHED = 3


def _run_with(monkeypatch: pytest.MonkeyPatch, run: Any) -> None:
    """The study's matrix runs through ``run`` (run_all's default runner)."""
    defaults = dict(study.run_all.__kwdefaults__ or {})
    monkeypatch.setattr(study.run_all, "__kwdefaults__", {**defaults, "run": run})


def _quick_keys() -> list[str]:
    return [s.key for s in matrix.build_matrix(matrix.QUICK_CONFIG)]


def test_a_signal_after_three_runs_keeps_them(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = execute
    calls: list[str] = []
    holder: dict[str, Any] = {}

    def counted(spec: matrix.RunSpec, seed: int, out: Path) -> Any:
        row = real(spec, seed, out)
        calls.append(spec.key)
        if len(calls) == FINISHED:  # as the SIGTERM handler does (vbus.cli_common)
            holder["stop"].request("SIGTERM")
        return row

    _run_with(monkeypatch, counted)
    original = study.study

    def with_stop(args: Any, stop: Any = None) -> int:
        holder["stop"] = stop
        return original(args, stop)

    monkeypatch.setattr(study, "study", with_stop)
    out = tmp_path / "out"
    code = study.main(["--quick", "--no-figures", "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 143, err
    keys = _quick_keys()
    assert f"stopped by SIGTERM after {FINISHED} of {len(keys)} runs" in err
    assert "partial results.json" in err
    doc = json.loads((out / "results.json").read_text())
    assert [r["key"] for r in doc["runs"]] == keys[:FINISHED]
    assert doc["stopped_by"] == "SIGTERM"
    assert "error" not in doc
    assert doc["runs_not_run"][: len(keys) - FINISHED] == keys[FINISHED:]
    assert "real_car" not in doc  # its runs never ran: no verdict over them
    assert doc["security"]["cases"] == []
    check_output("study", out / "results.json")
    report = (out / "report.md").read_text()
    assert "partial" in report.splitlines()[0].lower()
    assert "SIGTERM" in report and "Verdict" not in report


def test_one_runs_error_keeps_the_runs_before_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    real = execute
    calls: list[str] = []

    def full_disk_at_the_fourth(spec: matrix.RunSpec, seed: int, out: Path) -> Any:
        if len(calls) == FINISHED:
            raise OSError(errno.ENOSPC, "No space left on device")
        calls.append(spec.key)
        return real(spec, seed, out)

    _run_with(monkeypatch, full_disk_at_the_fourth)
    out = tmp_path / "out"
    code = study.main(["--quick", "--no-figures", "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1, err
    keys = _quick_keys()
    assert f"error: run {keys[FINISHED]}: " in err and "No space left on device" in err
    doc = json.loads((out / "results.json").read_text())
    assert [r["key"] for r in doc["runs"]] == keys[:FINISHED]
    assert doc["stopped_by"] == "error"
    assert keys[FINISHED] in doc["error"] and "No space left on device" in doc["error"]
    assert doc["runs_not_run"][: len(keys) - FINISHED] == keys[FINISHED:]
    check_output("study", out / "results.json")
    assert "partial" in (out / "report.md").read_text().splitlines()[0].lower()


def test_a_complete_study_has_no_partial_keys() -> None:
    fields = set(StudyResults.__dataclass_fields__)
    assert {"stopped_by", "error", "runs_not_run"} <= fields
    for name in ("stopped_by", "error", "runs_not_run"):
        assert StudyResults.__dataclass_fields__[name].default is not None


def test_an_attack_case_that_raises_keeps_the_security_cases_before_it(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The security phase's third case raises: every matrix and real-car run is kept, and so
    are the two security cases before it (before, the study ended with nothing written)."""
    real = campaign_runner.run_attack_case
    seen: list[str] = []

    def third_raises(case: Any, *args: Any, **kwargs: Any) -> Any:
        seen.append(case.key)
        if len(seen) == 3:
            raise ZeroDivisionError("division by zero")
        return real(case, *args, **kwargs)

    monkeypatch.setattr(campaign_runner, "run_attack_case", third_raises)
    out = tmp_path / "out"
    code = study.main(["--quick", "--no-figures", "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 1, err
    assert f"error: security: case {seen[2]}: division by zero" in err, err
    doc = json.loads((out / "results.json").read_text())
    assert [r["key"] for r in doc["runs"]] == _quick_keys()
    assert "real_car" in doc
    assert [c["key"] for c in doc["security"]["cases"]] == seen[:2]
    assert doc["stopped_by"] == "error" and seen[2] in doc["error"]
    assert doc["runs_not_run"][0] == seen[2]
    check_output("study", out / "results.json")


def test_a_signal_during_the_figures_is_the_exit_code_and_skips_the_rest(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # results.json is whole when the figures start; a SIGINT then must not be swallowed (exit
    # 0, every figure made): the figures not yet made are skipped, report.md written, exit 130.
    holder: dict[str, Any] = {}
    original = study.study

    def with_stop(args: Any, stop: Any = None) -> int:
        holder["stop"] = stop
        return original(args, stop)

    made: list[str] = []

    def first_figures(*args: Any, **kwargs: Any) -> list[str]:
        made.append("matrix")
        holder["stop"].request("SIGINT")  # as the SIGINT handler does (vbus.cli_common)
        return []

    def car_figures(*args: Any, **kwargs: Any) -> list[str]:
        made.append("car")
        return []

    monkeypatch.setattr(study, "study", with_stop)
    monkeypatch.setattr(study.figures, "make_figures", first_figures)
    monkeypatch.setattr(study.figures_car, "make_figures", car_figures)
    out = tmp_path / "out"
    code = study.main(["--quick", "--workers", "1", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 130, err
    assert made == ["matrix"]
    assert (
        "stopped by SIGINT after the runs: results.json complete, report.md written (the "
        "real-car figures not made)" in err
    )
    doc = json.loads((out / "results.json").read_text())
    assert "stopped_by" not in doc and len(doc["runs"]) == len(_quick_keys())
    assert (out / "report.md").is_file()
