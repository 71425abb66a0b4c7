"""``brake-jitter --replicas N``: one replica is the default campaign byte for byte; a case on
the edge of a criterion fails in some replicas only, and the table, ``results.json`` and the exit
code say so; where replicas do not apply they are refused."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from tests.helpers.cli import usage_error_lines
from tests.helpers.results_docs import check_output
from tools.campaign.records import JitterRow, ReplicaOutcome
from tools.jitter import cli as jitter
from tools.jitter.records import JitterResults

SMALL = ["--roads", "dry", "--speeds", "50", "--periods", "10,20", "--jitters", "0",
         "--faults", "crc"]  # fmt: skip
# A case of the default grid (its seed there, 31) on the edge of no_lock: alone it passes, no
# lock at all; started later in the schedule its wheel locks in the stop's last km/h for 0.048,
# 0.196 and 0.140 s against the 50 ms allowed.
EDGE = ["--roads", "icy", "--speeds", "80", "--periods", "10", "--jitters", "0", "--faults", "",
        "--seed", "31"]  # fmt: skip
EDGE_KEY = "fblpid_icy_80kmh_T10_J0"


def _campaign(
    argv: list[str], out: Path, capsys: pytest.CaptureFixture[str]
) -> tuple[int, str, dict[str, bytes]]:
    """Exit code, stdout and every file written of ``brake-jitter argv --out out --log``."""
    out.mkdir()
    code = jitter.main([*argv, "--out", str(out), "--log", str(out / "jb.log")])
    files = {p.name: p.read_bytes() for p in sorted(out.iterdir())}
    return code, capsys.readouterr().out, files


def test_one_replica_is_the_default_campaign_byte_for_byte(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    default = _campaign(SMALL, tmp_path / "default", capsys)
    one = _campaign([*SMALL, "--replicas", "1"], tmp_path / "one", capsys)
    assert one == default
    code, table, files = default
    assert len([n for n in files if n.endswith(".log")]) == 3  # one log per case
    totals = re.search(r"^(\d+)/3 cases passed$", table, re.M)
    assert "fails" not in table and totals is not None
    assert code == (0 if totals.group(1) == "3" else 1)
    assert all("replicas" not in row for row in json.loads(files["results.json"])["cases"])


def test_a_case_on_the_edge_fails_in_some_replicas_only(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    alone, single_table, single = _campaign([*EDGE, "--no-figure"], tmp_path / "single", capsys)
    assert alone == 0 and single_table.splitlines()[-1] == "1/1 cases passed"  # one run: PASS
    argv = [*EDGE, "--replicas", "4", "--no-figure"]
    code, table, files = _campaign(argv, tmp_path / "out", capsys)
    doc = check_output("jitter", tmp_path / "out" / "results.json")
    assert isinstance(doc, JitterResults)
    (row,) = doc.cases
    assert isinstance(row, JitterRow)
    outcome = row.replicas
    assert isinstance(outcome, ReplicaOutcome)
    assert row.case.key == EDGE_KEY and outcome.runs == 4
    assert 0 < outcome.failed < 4, outcome  # the replicas disagree
    assert outcome.failed_criteria == {"no_lock": outcome.failed}
    assert outcome.per_replica[0].passed and not row.passed and code == 1  # not a pass
    limit = doc.criteria.max_lock_s
    assert [r.passed for r in outcome.per_replica] == [r.lock_s <= limit for r in
                                                       outcome.per_replica]  # fmt: skip
    # Its figures are replica 0's, the table's fails cell says in how many it failed.
    assert outcome.per_replica[0].lock_s == row.metrics.lock_s
    line = next(x for x in table.splitlines() if x.startswith(EDGE_KEY))
    assert f" {outcome.failed}/4 " in line and line.endswith(f"no_lock({outcome.failed})")
    assert table.splitlines()[-1] == (
        "0/1 cases passed in every one of 4 replicas; 1 cases failed in some replicas only "
        "(0 < k < N)"
    )
    # One log per replica: replica 0's is the case's own, the single run's byte for byte.
    logs = sorted(n for n in files if n.endswith(".log"))
    assert logs == [f"jb-0000-{EDGE_KEY}.log"] + [
        f"jb-0000-{EDGE_KEY}_rep{k}of4.log" for k in (1, 2, 3)
    ]
    assert files[logs[0]] == single[logs[0]] and len({files[n] for n in logs}) == 4


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--target", "bus", "-i", "virtual", "-c", "x"], "--replicas is for the sim target"),
        (["--attacks", "crc-flood"], "--replicas is for the grid and --sample cases"),
    ],
)
def test_replicas_where_they_do_not_apply_are_a_usage_error(
    argv: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    err = usage_error_lines(capsys, jitter.main, [*argv, "--replicas", "2"])
    assert err[-1].startswith("brake-jitter: error: " + message)


def test_replicas_must_be_an_integer_from_1_to_100(capsys: pytest.CaptureFixture[str]) -> None:
    # At most 100: every replica is built before the first runs (a million of each of the
    # default grid's cases would fill the memory first).
    for bad in ("0", "-1", "2.5", "x", "101"):
        last = usage_error_lines(capsys, jitter.main, ["--replicas", bad])[-1]
        assert last.startswith("brake-jitter: error: argument --replicas: "), last
