"""``brake-jitter --target bus``: a case that a stop signal interrupts is not run, not a verdict
on the ECU; the campaign ends as a stopped one does (the finished cases reported, how many
were not run, ``"stopped_by"`` the signal).

In-process runs on python-can's ``virtual`` bus with no ECU on it; the signal is a real one,
sent by this process to itself while the case's wall-clock runner runs (caught by the CLI's
handler: :func:`vbus.cli_common.run_cli`).
"""

from __future__ import annotations

import json
import os
import signal
from pathlib import Path

import pytest

import vbus.wall
from tools.jitter import cli as jitter

SMALL = ["--roads", "dry", "--periods", "10", "--jitters", "0", "--faults", ""]
# No ECU on these buses: each case starts at once, with no standstill before it.
BUS = ["--target", "bus", "-i", "virtual", "--max-s", "0.2", "--no-figure",
       "--pause-s", "0", "--wait-ecu-s", "0"]  # fmt: skip


class _SignalledRunner(vbus.wall.WallRunner):
    """The wall-clock runner, but the run of case number ``at`` (from 0) gets ``signum`` as it
    starts (the case is then running: its node is hosted, its stop requested)."""

    at = 0
    signum = signal.SIGINT
    runs = 0

    def run(self) -> vbus.wall.WallStats:
        index = type(self).runs
        type(self).runs += 1
        if index == self.at:
            os.kill(os.getpid(), self.signum)
        return super().run()


@pytest.mark.parametrize(("signum", "at"), [(signal.SIGINT, 1), (signal.SIGTERM, 0)])
def test_a_case_interrupted_by_a_signal_is_not_run_not_failed(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    signum: signal.Signals,
    at: int,
) -> None:
    # The interrupted case (the car had not stopped, wall.stop_reason "stopped") is not
    # judged: no row, not in the table's "k/n cases passed", not among results.json's cases.
    runner = type("Runner", (_SignalledRunner,), {"at": at, "signum": signum, "runs": 0})
    monkeypatch.setattr(vbus.wall, "WallRunner", runner)
    out = tmp_path / "out"
    channel = f"jitter-interrupted-{signum.name}"
    rc = jitter.main([*SMALL, "--speeds", "50,60", *BUS, "-c", channel, "--out", str(out)])
    captured = capsys.readouterr()
    doc = json.loads((out / "results.json").read_text())
    keys = [r["key"] for r in doc["cases"]]
    assert runner.runs == at + 1  # no case started after the stop
    assert len(keys) == at  # the finished cases only
    assert all(r["wall"]["stop_reason"] != "stopped" for r in doc["cases"])
    assert doc["stopped_by"] == signum.name
    assert f"{2 - at} of 2 cases not run: the campaign was stopped by {signum.name}" in (
        captured.out
    )
    assert f"/{at} cases passed" in captured.out  # the table counts the finished cases
    assert f"brake-jitter: stopped by {signum.name} after {at}/2 cases" in captured.err
    assert rc == 128 + signum  # a stopped campaign's exit code, as on the simulated target


def test_the_log_of_the_interrupted_case_is_counted(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Case 0 runs whole; case 1 gets SIGTERM as it starts: its log, up to the stop, is written.
    runner = type("Runner", (_SignalledRunner,), {"at": 1, "signum": signal.SIGTERM, "runs": 0})
    monkeypatch.setattr(vbus.wall, "WallRunner", runner)
    argv = [*SMALL, "--speeds", "50,60", *BUS, "-c", "jitter-interrupted-log",
            "--log", str(tmp_path / "jb.log")]  # fmt: skip
    jitter.main(argv)
    err = capsys.readouterr().err
    assert len(list(tmp_path.glob("jb-*.log"))) == 2
    assert "brake-jitter: 2 log file(s) (1 of a case with no row: " in err, err
