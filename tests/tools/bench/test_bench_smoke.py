"""Smoke test of the benchmark harness: tiny counts, output files and schema; never timings."""

from __future__ import annotations

import json
import os
import stat
from pathlib import Path

import pytest

from dbc.codec import Codec
from tests.helpers.cli import usage_error_lines
from tests.helpers.results_docs import check_output
from tools.bench import cli as bench
from tools.bench.profiling import OURS, PACKAGES, REST, classify
from tools.bench.records import BenchResults
from tools.bench.report import render
from tools.bench.sim import (
    StopCase,
    _run_until_stopped,
    _sim_stop,
    bench_stops,
    record_stop_work,
    replay_bus,
)

SUMMARY_KEYS = {"median", "min", "max", "p25", "p75", "n"}


@pytest.fixture
def no_benchmark(monkeypatch: pytest.MonkeyPatch) -> None:
    """brake-bench's benchmarks fail the test if they run: a refusal must come before them
    (they take minutes), not as a traceback at the end."""

    def must_not_run(args: object) -> object:
        raise AssertionError("the benchmarks ran")

    monkeypatch.setattr(bench, "run", must_not_run)


def test_bench_writes_markdown_and_json(tmp_path: Path) -> None:
    argv = ["--out", str(tmp_path), "--repeats", "2", "--codec-number", "20", "--only", "codec"]
    assert bench.main(argv) == 0
    doc = json.loads((tmp_path / "benchmarks.json").read_text())
    assert {"date", "machine", "settings", "codec"} <= doc.keys()
    assert {"cpu", "cores", "python", "cantools", "python-can"} <= doc["machine"].keys()
    for key in ("codec", "cantools", "struct", "codec_vs_struct"):
        assert set(doc["codec"][key]) == SUMMARY_KEYS
        assert doc["codec"][key]["n"] == 2
    text = (tmp_path / "BENCHMARKS.md").read_text()
    assert "# Benchmarks" in text and "## 3. Frame codec" in text


@pytest.mark.parametrize("name", ["benchmarks.json", "BENCHMARKS.md"])
@pytest.mark.usefixtures("no_benchmark")
def test_a_directory_in_the_way_of_an_output_fails_before_any_benchmark(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    (tmp_path / name).mkdir()
    assert bench.main(["--out", str(tmp_path), "--only", "codec"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"brake-bench: error: --out {tmp_path / name}: is a directory"
    )


@pytest.mark.usefixtures("no_benchmark")
def test_a_previous_page_not_utf8_fails_before_any_benchmark(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Its notes are kept: it was read with read_text after every row had run, a
    # UnicodeDecodeError traceback at the end of the whole benchmark.
    page = tmp_path / "BENCHMARKS.md"
    page.write_bytes(b"# x\n\xff")
    assert bench.main(["--out", str(tmp_path), "--only", "codec"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"brake-bench: error: --out {page}: not UTF-8 text (byte 0xff at offset 4): its notes "
        "cannot be kept; move it away"
    )


@pytest.mark.usefixtures("no_benchmark")
def test_a_huge_previous_page_fails_before_any_benchmark(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    page = tmp_path / "BENCHMARKS.md"
    with page.open("wb") as handle:
        handle.truncate(bench.PAGE_MAX_BYTES + 1)  # sparse: nothing is written
    assert bench.main(["--out", str(tmp_path), "--only", "codec"]) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"brake-bench: error: --out {page}: larger than 1 MiB: its notes cannot be kept; move it "
        "away"
    )


def test_the_notes_of_the_previous_page_are_read_bounded(tmp_path: Path) -> None:
    page = tmp_path / "BENCHMARKS.md"
    assert bench.previous_page(page) is None
    page.write_text("# Benchmarks\n\nold\n", encoding="utf-8")
    assert bench.previous_page(page) == "# Benchmarks\n\nold\n"


@pytest.mark.parametrize("name", ["benchmarks.json", "BENCHMARKS.md"])
@pytest.mark.usefixtures("no_benchmark")
def test_a_fifo_at_an_output_fails_before_any_benchmark(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], name: str
) -> None:
    # Both are replaced whole: a FIFO there would be removed, not written into.
    os.mkfifo(tmp_path / name)
    assert bench.main(["--out", str(tmp_path), "--only", "codec"]) == 1
    assert (
        capsys.readouterr()
        .err.strip()
        .splitlines()[-1]
        .startswith(f"brake-bench: error: --out {tmp_path / name}: not a regular file (a FIFO)")
    )
    assert stat.S_ISFIFO(os.lstat(tmp_path / name).st_mode)


def test_a_write_that_fails_at_the_end_is_one_error_line(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # A full disk at the end is one error line, not a traceback.
    def full(path: object, record: object) -> None:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(bench, "write_json", full)
    argv = ["--out", str(tmp_path), "--repeats", "2", "--codec-number", "20", "--only", "codec"]
    assert bench.main(argv) == 1
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        "brake-bench: error: [Errno 28] No space left on device"
    )


def test_a_page_unreadable_at_the_end_leaves_both_outputs_as_they_were(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The page is read again at the end (notes edited during the run are kept): one that
    # turned unreadable meanwhile must not leave a new benchmarks.json beside the old page.
    page = tmp_path / "BENCHMARKS.md"

    def spoil_the_page(args: object) -> object:
        page.write_bytes(b"# x\n\xff")
        return {}

    monkeypatch.setattr(bench, "run", spoil_the_page)
    assert bench.main(["--out", str(tmp_path), "--only", "codec"]) == 1
    assert "not UTF-8 text" in capsys.readouterr().err
    assert not (tmp_path / "benchmarks.json").exists()
    assert page.read_bytes() == b"# x\n\xff"


def test_stop_rows_have_every_loop_and_ratio() -> None:
    rows = bench_stops([StopCase.on("dry", 0.01)], repeats=1)
    row = rows[0].to_json()
    for loop in ("sim", "direct", "naive"):
        assert set(row[loop]["speed_x_realtime"]) == SUMMARY_KEYS
        # Same stop in all three loops: the car reaches 4 km/h at about the same time.
        assert abs(row["simulated_s"][loop] - row["simulated_s"]["direct"]) < 0.05
    assert set(row["cost_vs_direct"]) == SUMMARY_KEYS
    for part in ("codec_vs_direct", "bus_vs_direct", "nodes_vs_direct"):
        assert set(row[part]) == SUMMARY_KEYS
    assert 0 < row["codec"]["frames_decoded"] < row["codec"]["frames_sent"]
    doc = BenchResults(date="d", machine=bench.machine(), settings={}, stops=rows)
    text = render(doc)
    assert "dry-10ms" in text
    (goal,) = [line for line in text.splitlines() if line.startswith("- CAN layer")]
    nodes_alone = 1 + row["nodes_vs_direct"]["median"]
    assert f"nodes alone {nodes_alone:.2f}×" in goal


def test_profile_section_and_json(tmp_path: Path) -> None:
    argv = ["--out", str(tmp_path), "--repeats", "2", "--codec-number", "20"]
    assert bench.main([*argv, "--only", "codec", "profile"]) == 0
    check_output("bench", tmp_path / "benchmarks.json")
    doc = json.loads((tmp_path / "benchmarks.json").read_text())
    profile = doc["profile"]
    assert {"case", "profiler", "note", "sim", "direct", "sim_minus_direct_ms"} <= profile.keys()
    assert profile["case"] == "dry-10ms"
    assert set(profile["sim_minus_direct_ms"]) == set(PACKAGES)
    for loop in ("sim", "direct"):
        packages = profile[loop]["packages"]
        assert list(packages) == list(PACKAGES)
        assert abs(sum(p["share_pct"] for p in packages.values()) - 100.0) < 0.5
        for name in OURS:
            assert len(packages[name]["top"]) <= 3
            assert all({"function", "self_ms"} == set(t) for t in packages[name]["top"])
    # The bus loop runs our codec and bus; the direct loop none of them.
    assert profile["sim"]["packages"]["dbc"]["share_pct"] > 0
    assert profile["sim"]["packages"]["vbus"]["share_pct"] > 0
    assert profile["direct"]["packages"]["vbus"]["self_ms"] == 0
    text = (tmp_path / "BENCHMARKS.md").read_text()
    assert "## 7. Where the time goes" in text and "sim − direct" in text
    assert "shares, not the absolute ms" in text


def test_profile_classifies_by_top_level_package() -> None:
    site = "/work/x/.venv/lib/python3.11/site-packages"
    assert classify((f"{site}/cantools/database/can/message.py", 1, "f")) == "cantools"
    assert classify(("~", 0, "<built-in method e2e.p01.e2e_p01_protect>")) == "e2e"
    assert classify(("~", 0, "<method 'reduce' of 'numpy.ufunc' objects>")) == "numpy"
    assert classify(("~", 0, "<built-in method builtins.len>")) == REST
    assert classify(("/usr/lib/python3.11/dataclasses.py", 1, "f")) == REST


def test_stop_work_is_the_frames_of_the_stop_and_what_their_receivers_decode() -> None:
    work = record_stop_work(StopCase.on("dry", 0.01))
    codec = Codec()
    names = [name for name, _, _ in work.encodes]
    assert len(names) == work.frames_sent
    # In the DBC the ECU receives WHEEL_SPEED and BRAKE_DEMAND, the plant BRAKE_PRESSURE_CMD;
    # ECU_STATUS and PLANT_STATE are for observers, which this stop has none of.
    decoded = {name for name, flag in zip(names, work.decoded, strict=True) if flag}
    assert decoded == {"WHEEL_SPEED", "BRAKE_DEMAND", "BRAKE_PRESSURE_CMD"}
    assert work.decodes == sum(1 for n in names if n in decoded)
    # The recorded calls re-encode to frames of the named messages.
    name, signals, counter = work.encodes[0]
    assert codec.message_name(codec.encode(name, signals, counter).arbitration_id) == name


def test_the_bus_replay_carries_the_stop_frame_for_frame_at_the_same_instants() -> None:
    case = StopCase.on("dry", 0.01)
    work = record_stop_work(case)
    sim, plant = _sim_stop(case, work.seed, Codec())
    original = _run_until_stopped(sim, plant)
    replayed = replay_bus(work)
    assert [(f.time_ns, f.sender, f.frame) for f in replayed.log] == [
        (f.time_ns, f.sender, f.frame) for f in original.log
    ]


def test_secoc_row_times_every_operation_and_renders(tmp_path: Path) -> None:
    assert bench.main(["--out", str(tmp_path), "--only", "secoc", "--repeats", "1",
                       "--codec-number", "50"]) == 0  # fmt: skip
    check_output("bench", tmp_path / "benchmarks.json")
    doc = json.loads((tmp_path / "benchmarks.json").read_text())
    frame, stop = doc["secoc"]["frame"], doc["secoc"]["stop"]
    for name in ("encode", "encode_secure", "decode", "verify_decode", "secure_us", "verify_us"):
        assert frame[name]["median"] > 0 or name.endswith("_us"), name
    assert stop["case"] == "dry-10ms" and stop["secoc_wall_s"]["median"] > 0
    assert "## 8. SecOC" in (tmp_path / "BENCHMARKS.md").read_text()


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--only", "codec", "--quick-study"], "--quick-study: sets row(s) study, not run by"),
        (["--only", "codec", "--rt-priority", "10"], "--rt-priority: sets row(s) udp, vcan"),
        (["--only", "sim", "--wall-span-s", "5"], "--wall-span-s: sets row(s) udp, vcan"),
        (["--only", "study", "profile", "--repeats", "2"], "--repeats: sets row(s) sim, codec"),
        (["--only", "udp", "--codec-number", "10"], "--codec-number: sets row(s) codec, secoc"),
        (["--only", "codec", "--run-in-vcan", "/bin/true"], "--run-in-vcan: sets row(s) vcan"),
    ],
)
@pytest.mark.usefixtures("no_benchmark")
def test_a_flag_for_no_row_run_is_a_usage_error_before_any_benchmark(
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
    argv: list[str],
    message: str,
) -> None:
    # Each was taken and changed nothing (the vcan row said "unavailable", exit 0), while
    # benchmarks.json's settings claimed it.
    err = usage_error_lines(capsys, bench.main, ["--out", str(tmp_path), *argv])
    assert err[-1].startswith(f"brake-bench: error: {message}"), err
    assert list(tmp_path.iterdir()) == []  # nothing written


@pytest.mark.usefixtures("no_benchmark")
def test_a_vcan_script_not_there_is_one_error_line_before_any_benchmark(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # A file named is no matter of the command line alone: exit 1, its error line.
    argv = ["--out", str(tmp_path), "--only", "vcan", "--run-in-vcan", "/nonexistent"]
    assert bench.main(argv) == 1
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert line == "brake-bench: error: --run-in-vcan /nonexistent: no such file"
    assert list(tmp_path.iterdir()) == []  # nothing written
