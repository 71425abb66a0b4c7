"""``brake-jitter --log``: the line that counts the logs counts every log file the campaign
wrote, also after a stop signal: the replicas of the case that was running when it came (their
case has no row), and none that an earlier campaign left at a name this one did not reach.

The signal is a real one, sent by this process to itself from a case's run (caught by the
CLI's handler, :func:`vbus.cli_common.run_cli`): the run under way finishes, no other starts.
(The bus target's interrupted case: ``test_jitter_bus_interrupted.py``.)
"""

from __future__ import annotations

import os
import re
import signal
from pathlib import Path

import pytest

from tools.campaign import runner as campaign_runner
from tools.campaign.runner import Row, Unit
from tools.jitter import cli as jitter

# Two cases (periods 10 and 20 ms), no fault case: four runs with --replicas 2.
SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10,20", "--jitters", "0",
         "--faults", "", "--no-figure"]  # fmt: skip


def test_after_a_stop_the_count_has_the_logs_of_the_case_that_was_running(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # Runs: case 0 replicas 0 and 1, case 1 replica 0 (the signal comes in it), then nothing.
    real = campaign_runner.run_case
    runs: list[str] = []

    def signalled(case: Unit, criteria: object, log_path: str | None = None) -> Row:
        runs.append(case.key)
        if len(runs) == 3:
            os.kill(os.getpid(), signal.SIGINT)
        return real(case, criteria, log_path)  # type: ignore[arg-type]

    monkeypatch.setattr(campaign_runner, "run_case", signalled)
    logs = tmp_path / "logs"
    logs.mkdir()
    # An earlier campaign's log of the run this one never reaches: not counted.
    stale = logs / "jb-0001-fblpid_dry_50kmh_T20_J0_rep1of2.log"
    stale.write_text("(earlier)\n")
    before = stale.stat().st_mtime_ns
    rc = jitter.main([*SMALL, "--replicas", "2", "--log", str(logs / "jb.log")])
    err = capsys.readouterr().err
    assert len(runs) == 3, runs
    assert stale.stat().st_mtime_ns == before  # (not run: still the earlier campaign's)
    written = sorted(p.name for p in logs.iterdir() if p != stale)
    assert len(written) == 3, written
    line = re.search(r"^brake-jitter: (\d+) log file\(s\)(.*), the first (\S+)$", err, re.M)
    assert line is not None, err
    assert int(line.group(1)) == 3
    assert line.group(2) == " (1 of a case with no row: not finished when the campaign ended)"
    assert line.group(3) == str(logs / "jb-0000-fblpid_dry_50kmh_T10_J0.log")
    assert rc == 130  # (128 + SIGINT)


def test_a_whole_campaign_counts_every_replica_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc = jitter.main([*SMALL, "--replicas", "2", "--log", str(tmp_path / "jb.log")])
    err = capsys.readouterr().err
    assert len(list(tmp_path.glob("jb-*.log"))) == 4
    assert f"brake-jitter: 4 log file(s), the first {tmp_path / 'jb-0000-'}" in err
    assert "no row" not in err
    assert rc in (0, 1)  # (the verdicts are not this test's)
