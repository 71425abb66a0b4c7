"""Tier 3: the suite against an ECU process on a real bus, on the wall clock; percentiles only."""

from __future__ import annotations

import json
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path

import can
import pytest

from tests.helpers.netns import netns_unavailable_reason, private_netns

ROOT = Path(__file__).resolve().parents[2]
ECU = ROOT / "tests" / "process" / "node_proc.py"
SUITE = [
    "-m",
    "tools.jitter.cli",
    "--target",
    "bus",
    "--roads",
    "dry",
    "--speeds",
    # 80, not 40 km/h: the ECU process (node_proc: FBL+PID, nominal mu0 = 0.2) stops from
    # 40 km/h on dry at about 1.297 x the limit with jitter 0, on the 1.3 criterion's edge,
    # and fails it on a loaded host; from 80 km/h it is about 1.14.
    "80",
    "--periods",
    "10",
    "--jitters",
    "0,1",
    "--faults",
    "",
    "--max-s",
    "10",
]


def _check(out_dir: Path, returncode: int) -> None:
    doc = json.loads((out_dir / "results.json").read_text())
    assert len(doc["cases"]) == 2
    for row in doc["cases"]:
        assert row["metrics"]["stopped"], row
        # The ECU answered: statuses came back to the bench, and commands drove the plant.
        assert row["metrics"]["status_frames"] > 0, row
        assert row["metrics"]["commands_received"] > 0, row
        # The wall-clock run's lateness is reported, not judged: a starved host (the UML VM of
        # the vcan tier) moves even its median past 10 ms, and no test asserts a wall time.
        assert row["wall"]["ticks"] > 0 and row["wall"]["lateness_p50_ns"] >= 0, row["wall"]
        # Every criterion was judged. Which way is not asserted here: on the wall clock a
        # single host stall (50-160 ms, docs/BENCHMARKS.md) can lock the wheel on any case, so the
        # verdicts of this tier are the suite's output, not the test's (tier 2 asserts them
        # on the simulated clock, where they are deterministic).
        assert set(row["verdicts"].values()) <= {"pass", "fail", "n/a"}, row
        assert row["passed"] == ("fail" not in row["verdicts"].values()), row
    (clean,) = [r for r in doc["cases"] if r["perturbation"]["jitter_ms"] == 0]
    assert clean["perturbation"]["fault"] == "none"
    assert clean["verdicts"]["fault_entry"] == "n/a", clean  # no fault injected, none expected
    # The exit code is 0 exactly when every case passed.
    assert returncode == (0 if all(r["passed"] for r in doc["cases"]) else 1)


def _suite_against_ecu(
    bus: list[str],
    suite_args: list[str],
    popen: Callable[..., subprocess.Popen[str]],
    run: Callable[..., subprocess.CompletedProcess[str]],
) -> subprocess.CompletedProcess[str]:
    """The suite's bus target (``run``) against an ECU process (``popen``, stopped after the
    suite) on ``bus``, once the ECU has announced itself."""
    ecu = popen(
        [sys.executable, str(ECU), "--node", "ecu", "--announce", "1", *bus],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=ROOT,
    )
    with ecu:
        assert ecu.stdout is not None and ecu.stdout.readline().startswith("ticks")
        suite = run(
            [sys.executable, *SUITE, *bus, *suite_args],
            check=False,
            capture_output=True,
            text=True,
            timeout=90,
            cwd=ROOT,
        )
        ecu.terminate()
        ecu.communicate(timeout=30)
    return suite


@pytest.mark.netns
def test_bus_target_against_an_ecu_process_over_udp_multicast(tmp_path: Path) -> None:
    reason = netns_unavailable_reason()
    if reason is not None:
        pytest.skip(reason)
    bus = ["-i", "udp_multicast", "-c", "239.74.163.11"]
    log = tmp_path / "jb.asc"
    with private_netns() as ns:
        suite = _suite_against_ecu(
            bus, ["--out", str(tmp_path), "--log", str(log)], ns.popen, ns.run
        )
    assert suite.returncode in (0, 1), suite.stderr
    assert "cases passed" in suite.stdout
    _check(tmp_path, suite.returncode)
    # --log keeps the user's suffix (format) on the bus target too, one file per case.
    doc = json.loads((tmp_path / "results.json").read_text())
    for i, row in enumerate(doc["cases"]):
        path = tmp_path / f"jb-{i:04d}-{row['key']}.asc"
        with can.LogReader(str(path)) as reader:
            assert sum(1 for _ in reader) > 0, path
    assert not list(tmp_path.glob("jb-*.log"))


@pytest.mark.vcan
def test_bus_target_against_an_ecu_process_on_vcan(tmp_path: Path) -> None:
    bus = ["-i", "socketcan", "-c", "vcan0"]
    suite = _suite_against_ecu(bus, ["--out", str(tmp_path)], subprocess.Popen, subprocess.run)
    assert suite.returncode in (0, 1), suite.stderr
    _check(tmp_path, suite.returncode)
