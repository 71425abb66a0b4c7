"""An exception that ends a ``brake-jitter`` campaign (a case that raises, on either target, in
this process or on a local worker; a bus that will not open) is the campaign's end: one
``error:`` line, exit code 1, and ``results.json`` written with the finished cases,
``"stopped_by": "error"`` and the message, never left saying ``"running"`` (which tells its
reader the campaign is still going).

In-process runs; the bus target on python-can's ``virtual`` bus with no ECU on it.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest

import tools.campaign.cases
import tools.campaign.runner
import vbus.cli_common
from tools.jitter import cli as jitter
from tools.jitter.output import ResultsFile

# Three cases (50, 60, 70 km/h) of one road and timing; the one at 60 km/h raises.
THREE = ["--roads", "dry", "--speeds", "50,60,70", "--periods", "10", "--jitters", "0"]
SIM = [*THREE, "--faults", "", "--no-figure"]
# No ECU on these buses: each case starts at once, with no standstill before it.
BUS = [*SIM, "--target", "bus", "-i", "virtual", "--max-s", "0.2",
       "--pause-s", "0", "--wait-ecu-s", "0"]  # fmt: skip
BROKEN_SPEED_KMH = 60.0


def _errors(err: str) -> list[str]:
    return [line for line in err.splitlines() if "error:" in line]


def _breaks_at_60(real: Any) -> Any:
    """``real`` (a function taking a case first) that raises
    ZeroDivisionError for the case at :data:`BROKEN_SPEED_KMH`."""

    def broken(first: Any, *args: Any, **kwargs: Any) -> Any:
        if first.stop.speed_kmh == BROKEN_SPEED_KMH:
            raise ZeroDivisionError("division by zero")
        return real(first, *args, **kwargs)

    return broken


def _campaign(argv: list[str], out: Path, capsys: pytest.CaptureFixture[str]) -> Any:
    rc = jitter.main([*argv, "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    (line,) = _errors(err)
    return json.loads((out / "results.json").read_text(encoding="utf-8")), line


@pytest.mark.parametrize("workers", [1, 2])
def test_a_case_that_raises_in_simulated_time_ends_the_campaign_as_an_error(
    workers: int,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    # Besides the campaign's error: line and exit 1, results.json says it stopped by an error.
    # Local workers are forked: they run the patched function too.
    broken = _breaks_at_60(tools.campaign.runner.run_sim)
    monkeypatch.setattr(tools.campaign.runner, "run_sim", broken)
    out = tmp_path / "out"
    assert jitter.main([*SIM, "--workers", str(workers), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    (line,) = _errors(err)
    if not (out / "results.json").exists():  # two workers: the broken case ended it first
        assert workers == 2 and "no case ran" in err
        assert line == "brake-jitter: error: case fblpid_dry_60kmh_T10_J0: division by zero"
        return
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert doc["stopped_by"] == "error" and doc["cases_requested"] == 3
    assert doc["error"] == "case fblpid_dry_60kmh_T10_J0: division by zero"
    assert line == f"brake-jitter: error: {doc['error']}"
    assert doc["cases_run"] == len(doc["cases"])
    # The finished cases are kept, in case order; in-process the first one is always done.
    keys = [row["key"] for row in doc["cases"]]
    assert set(keys) <= {"fblpid_dry_50kmh_T10_J0", "fblpid_dry_70kmh_T10_J0"}
    assert keys == sorted(keys)
    if workers == 1:
        assert keys == ["fblpid_dry_50kmh_T10_J0"]


def test_a_case_that_raises_on_the_bus_ends_the_campaign_as_an_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Besides the error: line and exit 1, results.json says it stopped by an error, with the
    # case finished before it.
    real = tools.campaign.cases.make_plant
    monkeypatch.setattr(tools.campaign.cases, "make_plant", _breaks_at_60(real))
    doc, line = _campaign([*BUS, "-c", "jitter-error"], tmp_path / "out", capsys)
    assert (doc["cases_requested"], doc["cases_run"], doc["stopped_by"]) == (3, 1, "error")
    assert [row["key"] for row in doc["cases"]] == ["bus_dry_50kmh_T10_J0"]
    assert doc["error"] == "case bus_dry_60kmh_T10_J0: division by zero"
    assert line == f"brake-jitter: error: {doc['error']}"


def test_a_bus_that_will_not_open_leaves_an_earlier_campaigns_results_as_they_were(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    out.mkdir()
    # An earlier campaign's results: a campaign that ran no case has nothing to replace them
    # with (before, they became a file of no case).
    earlier = '{"stopped_by": null, "cases": [{"key": "k"}]}\n'
    (out / "results.json").write_text(earlier, encoding="utf-8")

    def refuse(_args: object) -> None:
        raise OSError("no such interface")

    monkeypatch.setattr(vbus.cli_common, "open_bus_from_args", refuse)
    assert jitter.main([*BUS, "-c", "jitter-closed", "--out", str(out)]) == 1
    err = capsys.readouterr().err
    assert _errors(err) == ["brake-jitter: error: no such interface"]
    assert f"no case ran: {out / 'results.json'} not written" in err
    assert (out / "results.json").read_text(encoding="utf-8") == earlier
    assert not (out / "passmap.png").exists()


def test_a_final_save_that_fails_names_the_file_and_what_it_holds(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The disk fills after the first case's save: the final write fails; the error line names
    # results.json (not the temporary file) and the save it holds instead.
    out = tmp_path / "out"
    write = ResultsFile.write

    def full_at_the_end(self: ResultsFile, rows: Any, stopped_by: Any, error: Any = None) -> None:
        if stopped_by != "running":
            raise OSError(28, "No space left on device", str(out / ".results.json.1.ab.tmp"))
        write(self, rows, stopped_by, error)

    monkeypatch.setattr(ResultsFile, "write", full_at_the_end)
    assert jitter.main([*SIM, "--workers", "1", "--out", str(out)]) == 1
    assert _errors(capsys.readouterr().err) == [
        f"brake-jitter: error: {out / 'results.json'}: not saved (No space left on device); it "
        'holds this campaign\'s save after 3 case(s) ("stopped_by": "running"), not the end'
    ]
    assert json.loads((out / "results.json").read_text(encoding="utf-8"))["cases_run"] == 3


def test_a_campaign_that_ends_well_has_no_error_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "out"
    assert jitter.main([*SIM[:3], "50", *SIM[4:], "--out", str(out)]) == 0
    capsys.readouterr()
    doc = json.loads((out / "results.json").read_text(encoding="utf-8"))
    assert doc["stopped_by"] is None and "error" not in doc and doc["cases_run"] == 1
