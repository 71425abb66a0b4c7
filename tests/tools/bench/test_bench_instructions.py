"""Row 9: instruction counts under valgrind, their arithmetic, and the row's report."""

from __future__ import annotations

import shutil
import sys

import pytest

from tools.bench import instructions
from tools.bench import report as bench_report
from tools.bench.cli import machine
from tools.bench.records import BenchResults, InstructionBench, Unavailable
from tools.bench.report import render

needs_valgrind = pytest.mark.skipif(shutil.which("valgrind") is None, reason="no valgrind")


def test_the_total_is_read_from_cachegrinds_summary() -> None:
    stderr = "==12== Cachegrind, a cache profiler\n==12== \n==12== I   refs:      2,012,363,529\n"
    assert instructions.parse_total(stderr) == 2_012_363_529


def test_no_summary_is_an_error_naming_what_valgrind_said() -> None:
    with pytest.raises(RuntimeError, match="no instruction count: valgrind: bad option"):
        instructions.parse_total("valgrind: bad option --x\n")


def _loop_argv(passes_per_call: int) -> object:
    def argv(calls: int) -> list[str]:
        # A warm-up call, then `calls` more, as a workload process makes them.
        loop = f"for _ in range({(1 + calls) * passes_per_call}): pass"
        return [sys.executable, "-S", "-c", loop]

    return argv


@needs_valgrind
def test_one_calls_count_is_the_difference_over_the_calls() -> None:
    small = instructions.per_call(_loop_argv(20_000), 2)  # type: ignore[arg-type]
    double = instructions.per_call(_loop_argv(40_000), 2)  # type: ignore[arg-type]
    assert small > 20_000  # a loop pass is several instructions
    # Twice the work per call: twice the count, the interpreter's start cancelled out.
    assert double / small == pytest.approx(2.0, rel=0.02)
    # And the same count however many calls amortise it.
    assert instructions.per_call(_loop_argv(20_000), 4) == pytest.approx(  # type: ignore[arg-type]
        small, rel=0.02
    )


def test_calls_must_be_counted() -> None:
    with pytest.raises(ValueError, match="at least 1"):
        instructions.per_call(_loop_argv(1), 0)  # type: ignore[arg-type]


def test_a_failing_process_is_an_error(monkeypatch: pytest.MonkeyPatch) -> None:
    if shutil.which("valgrind") is None:
        pytest.skip("no valgrind")
    with pytest.raises(RuntimeError, match="exited 3"):
        instructions.count_instructions([sys.executable, "-S", "-c", "raise SystemExit(3)"])


def test_without_valgrind_the_row_is_unavailable(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(instructions.shutil, "which", lambda _name: None)
    row = instructions.bench_instructions()
    assert isinstance(row, Unavailable) and "valgrind" in row.unavailable


@pytest.mark.parametrize("name", instructions.WORKLOADS)
def test_each_workload_runs_as_its_process_would(name: str) -> None:
    assert instructions.main([name, "0"]) == 0


def test_a_wrong_command_line_prints_the_usage(capsys: pytest.CaptureFixture[str]) -> None:
    assert instructions.main(["sim"]) == 2
    assert "usage: python -m tools.bench.instructions {sim,direct,codec,bus} CALLS" in (
        capsys.readouterr().err
    )
    with pytest.raises(ValueError, match="unknown workload 'fast'"):
        instructions.main(["fast", "1"])


def test_the_row_reports_counts_ratios_and_the_goals_companion() -> None:
    # Made-up counts: the report's arithmetic is the ratios' own, checked against them.
    row = InstructionBench(
        case="dry-10ms", tool="valgrind-3.19.0 cachegrind, no cache simulation", calls=5,
        sim=90e6, direct=30e6, codec=24e6, bus=21e6,
        sim_vs_direct=3.0, codec_vs_direct=0.8, bus_vs_direct=0.7, nodes_vs_direct=0.5,
    )  # fmt: skip
    text = render(BenchResults(date="d", machine=machine(), settings={}, instructions=row))
    assert "| 90.0 | 30.0 | 24.0 | 21.0 | 3.00 | 0.80 · 0.70 · 0.50 |" in text
    (goal,) = [line for line in text.splitlines() if "CAN layer in instructions" in line]
    assert goal == bench_report._instruction_goal(row) and "3.00×" in goal
    missing = BenchResults(
        date="d", machine=machine(), settings={}, instructions=Unavailable("valgrind not found")
    )
    assert "Not measured: valgrind not found." in render(missing)


def test_the_row_is_the_counts_and_their_ratios(monkeypatch: pytest.MonkeyPatch) -> None:
    counts = {"sim": 88e6, "direct": 29e6, "codec": 26e6, "bus": 22e6}

    def per_call(make_argv: object, calls: int) -> float:
        argv = make_argv(calls)  # type: ignore[operator]
        assert argv[1:3] == ["-m", "tools.bench.instructions"] and calls == 3
        return counts[argv[3]]

    monkeypatch.setattr(instructions, "per_call", per_call)
    monkeypatch.setattr(instructions.shutil, "which", lambda _name: "/usr/bin/valgrind")
    row = instructions.bench_instructions(calls=3)
    assert isinstance(row, InstructionBench)
    assert (row.sim, row.direct, row.codec, row.bus) == (88e6, 29e6, 26e6, 22e6)
    assert row.sim_vs_direct == pytest.approx(88 / 29)
    assert row.nodes_vs_direct == pytest.approx((88 - 26 - 22 - 29) / 29)
    assert row.case == "dry-10ms" and row.calls == 3
