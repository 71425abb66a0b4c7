"""The results formats: committed schemas and docs match the records; real outputs match them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from tests.helpers.results_docs import DOCUMENTS, RESULTS_MD, check_output, results_md, schema_path
from tools.bench import cli as bench
from tools.bench.records import BenchResults
from tools.common.records_schema import schema_text
from tools.jitter import cli as jitter
from tools.jitter.records import JitterResults

FIX = "run `make schema` (python -m tests.helpers.results_docs) and commit the result"


@pytest.mark.parametrize(("name", "record", "title"), DOCUMENTS)
def test_the_committed_schema_is_the_records(name: str, record: type, title: str) -> None:
    assert schema_path(name).read_text(encoding="utf-8") == schema_text(record, title), FIX


def test_the_field_reference_of_results_md_is_the_records() -> None:
    text = RESULTS_MD.read_text(encoding="utf-8")
    assert text == results_md(text), FIX


def test_a_jitter_campaign_matches_its_schema(tmp_path: Path) -> None:
    argv = ["--roads", "dry", "--speeds", "50", "--periods", "10", "--jitters", "0,2",
            "--faults", "crc,sensor-stop", "--out", str(tmp_path), "--no-figure"]  # fmt: skip
    assert jitter.main(argv) == 0
    doc = check_output("jitter", tmp_path / "results.json")
    assert isinstance(doc, JitterResults) and doc.cases_run == 4
    # Only a fault case carries the figures of a fault (the key is absent elsewhere).
    raw = json.loads((tmp_path / "results.json").read_text())["cases"]
    has = [(c["perturbation"]["fault"], "recovery_s" in c["metrics"]) for c in raw]
    assert has == [("none", False), ("none", False), ("crc", True), ("sensor-stop", True)]


def test_an_attack_campaign_matches_its_schema(tmp_path: Path) -> None:
    argv = ["--attacks", "forge-cmd-release,crc-flood", "--out", str(tmp_path)]
    assert jitter.main(argv) == 0
    doc = check_output("jitter", tmp_path / "results.json")
    assert isinstance(doc, JitterResults) and len(doc.cases) == 4


def test_the_committed_benchmark_run_matches_its_schema() -> None:
    # docs/benchmarks.json is a whole `make bench` run: every row kind (the stops, the wall-clock
    # rows, the study, the profile, SecOC, instructions) as the bench wrote it.
    doc = check_output("bench", RESULTS_MD.parent / "benchmarks.json")
    assert isinstance(doc, BenchResults) and doc.stops


def test_a_benchmark_run_matches_its_schema(tmp_path: Path) -> None:
    argv = ["--out", str(tmp_path), "--repeats", "2", "--codec-number", "20", "--only", "codec"]
    assert bench.main(argv) == 0
    check_output("bench", tmp_path / "benchmarks.json")
