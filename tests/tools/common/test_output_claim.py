"""Two runs given one ``--out``: the second is refused before its first run, the first's
results left alone.

Before, both wrote ``DIR/results.json`` (brake-jitter after every case, brake-study at the
end): each save replaced the other's file, and the last one won without a word.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from tools.common.output import claimed_output_dir
from tools.jitter import cli as jitter_cli
from tools.study import cli as study_cli
from vbus.errors import VbusError

FIRST_RUNS = '{"the first run": "still writing"}\n'
ONE_CASE = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0"]


def test_a_directory_is_claimed_by_one_run_at_a_time(tmp_path: Path) -> None:
    refused = rf"^--out {tmp_path}: another run is writing into"
    first = claimed_output_dir(tmp_path)
    second = claimed_output_dir(tmp_path)
    with first, pytest.raises(VbusError, match=refused), second:
        pass
    with claimed_output_dir(tmp_path):  # released when the first run ended
        pass


def _refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], main: object, argv: list[str]
) -> list[str]:
    results = tmp_path / "results.json"
    results.write_text(FIRST_RUNS, encoding="utf-8")
    with claimed_output_dir(tmp_path):  # the first run, still writing
        assert callable(main)
        rc = main([*argv, "--out", str(tmp_path)])
    assert rc == 1
    assert results.read_text(encoding="utf-8") == FIRST_RUNS
    return capsys.readouterr().err.strip().splitlines()


def test_a_second_campaign_into_one_out_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _refused(tmp_path, capsys, jitter_cli.main, [*ONE_CASE, "--workers", "1"])
    assert err == [
        f"brake-jitter: error: --out {tmp_path}: another run is writing into it; wait for it "
        "to end or choose another --out"
    ]


def test_a_second_study_into_one_out_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    err = _refused(tmp_path, capsys, study_cli.main, ["--quick", "--workers", "1"])
    assert err == [
        f"brake-study: error: --out {tmp_path}: another run is writing into it; wait for it "
        "to end or choose another --out"
    ]


class _NoBus:
    def shutdown(self) -> None:
        pass


def test_a_realtime_study_into_an_out_being_written_is_refused(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch
) -> None:
    """--realtime adds its rows to results.json at its end: another run writing into the same
        --out would be replaced by it, or replace it. Refused before any process starts (before,
        it did not claim the directory). The bus check is a stand-in and no case may start: no
    socket is opened, no process started."""
    from tools.study import realtime

    monkeypatch.setattr(realtime, "open_bus_from_args", lambda args: _NoBus())

    def no_process(*args: object, **kwargs: object) -> None:
        raise AssertionError("a case started: its processes would use the real bus")

    monkeypatch.setattr(realtime, "run_real_case", no_process)
    with claimed_output_dir(tmp_path):  # the first run, still writing
        rc = study_cli.main(["--realtime", "-i", "udp_multicast", "--out", str(tmp_path)])
    assert rc == 1
    assert capsys.readouterr().err.strip().splitlines() == [
        f"brake-study: error: --out {tmp_path}: another run is writing into it; wait for it "
        "to end or choose another --out"
    ]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["logs"]
