"""--cpu and --rt-priority (vbus.scheduling): parsing, applying, and one-line refusals.

Applying changes the calling process, so it is tested in child processes; the pytest process
keeps its own scheduling.
"""

from __future__ import annotations

import argparse
import errno
import itertools
import os
import subprocess
import sys
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from vbus import scheduling
from vbus.scheduling import (
    ProcessScheduling,
    SchedulingError,
    apply_scheduling,
    cpu_list,
    format_cpus,
    rt_priority,
)

ROOT = Path(__file__).resolve().parents[2]
linux_only = pytest.mark.skipif(
    not hasattr(os, "sched_setaffinity"), reason="CPU affinity is a Linux call"
)


def _child(code: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True, timeout=60
    )


def _cli_child(module: str, argv: list[str]) -> subprocess.CompletedProcess[str]:
    """``module``'s ``main(argv)`` in a child process (scheduling changes the whole process)."""
    return _child(f"import sys; from {module} import main\nsys.exit(main({argv!r}))")


@pytest.mark.parametrize(
    ("text", "cpus"),
    [("1", {1}), ("0,2-3", {0, 2, 3}), ("3-3", {3}), (" 0 , 1 ", {0, 1}), ("1,1", {1})],
)
def test_cpu_list_reads_taskset_lists(text: str, cpus: set[int]) -> None:
    assert cpu_list(text) == frozenset(cpus)


@pytest.mark.parametrize("text", ["", "x", "1-", "-1", "3-1", "1,,2", "0.5", "1-2-3"])
def test_cpu_list_refuses_anything_else(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        cpu_list(text)


@given(st.frozensets(st.integers(0, 200), min_size=1))
def test_format_cpus_is_read_back_by_cpu_list(cpus: frozenset[int]) -> None:
    text = format_cpus(cpus)
    assert cpu_list(text) == cpus
    # Ranges are folded: no part ends where the next begins minus one.
    parts = [tuple(int(x) for x in p.split("-")) for p in text.split(",")]
    for left, right in itertools.pairwise(parts):
        assert right[0] > left[-1] + 1, text


def test_format_cpus_folds_runs() -> None:
    assert format_cpus({0, 1, 2}) == "0-2"
    assert format_cpus({0, 2, 3, 7}) == "0,2-3,7"


def test_cpu_list_refuses_an_absurd_range_before_building_it() -> None:
    with pytest.raises(argparse.ArgumentTypeError, match="beyond any CPU"):
        cpu_list("0-1000000000")


@pytest.mark.parametrize(("text", "value"), [("1", 1), ("99", 99), ("50", 50)])
def test_rt_priority_range(text: str, value: int) -> None:
    assert rt_priority(text) == value


@pytest.mark.parametrize("text", ["0", "100", "-5", "high", "1.5"])
def test_rt_priority_refuses_outside_1_99(text: str) -> None:
    with pytest.raises(argparse.ArgumentTypeError):
        rt_priority(text)


def test_nothing_requested_changes_nothing() -> None:
    before = os.sched_getaffinity(0) if hasattr(os, "sched_getaffinity") else None
    assert apply_scheduling() == ProcessScheduling()
    assert ProcessScheduling().describe() == "default scheduling"
    if before is not None:
        assert os.sched_getaffinity(0) == before


@linux_only
def test_affinity_is_applied_to_the_process() -> None:
    cpu = min(os.sched_getaffinity(0))
    out = _child(
        "import os; from vbus.scheduling import apply_scheduling\n"
        f"s = apply_scheduling(frozenset({{{cpu}}}))\n"
        "print(sorted(os.sched_getaffinity(0)), s.describe())"
    )
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"[{cpu}] CPUs {cpu}"


@linux_only
def test_a_cpu_outside_the_allowed_set_is_refused_with_the_allowed_set() -> None:
    allowed = os.sched_getaffinity(0)
    missing = max(allowed) + 1
    with pytest.raises(SchedulingError) as err:
        apply_scheduling(frozenset({missing}))
    message = str(err.value)
    assert f"CPU {missing} not available" in message
    assert format_cpus(allowed) in message
    assert os.sched_getaffinity(0) == allowed  # unchanged


@linux_only
def test_sched_fifo_is_applied_when_permitted() -> None:
    out = _child(
        "import os; from vbus.scheduling import SchedulingError, apply_scheduling\n"
        "try:\n    s = apply_scheduling(priority=7)\n"
        "except SchedulingError as e:\n    print('refused', e); raise SystemExit(0)\n"
        "print(os.sched_getscheduler(0) == os.SCHED_FIFO, os.sched_getparam(0).sched_priority,"
        " s.describe())"
    )
    assert out.returncode == 0, out.stderr
    if out.stdout.startswith("refused"):
        # Not root / no CAP_SYS_NICE here: the refusal must say why.
        assert "not permitted" in out.stdout and "CAP_SYS_NICE" in out.stdout
        pytest.skip("SCHED_FIFO not permitted on this host")
    assert out.stdout.strip() == "True 7 SCHED_FIFO 7"


def test_a_refused_priority_says_what_it_needs(monkeypatch: pytest.MonkeyPatch) -> None:
    def refuse(pid: int, policy: int, param: object) -> None:
        raise PermissionError(errno.EPERM, "Operation not permitted")

    monkeypatch.setattr(scheduling.os, "sched_setscheduler", refuse, raising=False)
    monkeypatch.setattr(scheduling.os, "SCHED_FIFO", 1, raising=False)
    with pytest.raises(SchedulingError, match=r"--rt-priority 20: not permitted .*CAP_SYS_NICE"):
        apply_scheduling(priority=20)


def test_an_out_of_range_priority_from_code_is_refused() -> None:
    with pytest.raises(SchedulingError, match="1-99"):
        apply_scheduling(priority=0)


@linux_only
@pytest.mark.parametrize("tool", ["tools.nodes.ecu_cli", "tools.nodes.plant_cli"])
def test_cli_refuses_an_unavailable_cpu_in_one_error_line(tool: str) -> None:
    missing = max(os.sched_getaffinity(0)) + 1
    out = _cli_child(tool, ["-i", "virtual", "--cpu", str(missing)])
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    errors = [line for line in lines if "error:" in line]
    allowed = format_cpus(os.sched_getaffinity(0))
    assert errors == [lines[-1]], out.stderr
    assert errors[0].endswith(
        f"error: --cpu {missing}: CPU {missing} not available to this process (allowed: {allowed})"
    )
    assert not any("scheduling:" in line for line in lines)


def test_a_bus_that_cannot_open_is_the_error_before_any_scheduling() -> None:
    out = _cli_child("tools.nodes.plant_cli", ["-i", "no_such_adapter", "--rt-priority", "3"])
    assert out.returncode == 1
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "unknown CAN interface 'no_such_adapter'" in lines[0], out.stderr


@linux_only
def test_cli_says_the_scheduling_it_applied() -> None:
    cpu = min(os.sched_getaffinity(0))
    out = _cli_child(
        "tools.nodes.ecu_cli", ["-i", "virtual", "--cpu", str(cpu), "--duration-s", "0.05"]
    )
    assert out.returncode == 0, out.stderr
    assert f"brake-ecu: scheduling: CPUs {cpu}" in out.stderr.splitlines()
