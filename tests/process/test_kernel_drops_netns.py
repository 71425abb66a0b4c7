"""Frames the kernel drops at a node's socket are counted (brake-ecu's summary, brake-plant's
results).

In a private network namespace, brake-ecu and brake-plant run a series of stops. Once the first
stop has ended, both are stopped (SIGSTOP) and ``tests/process/flood_sender.py`` sends a burst
of one-byte datagrams to the group, many more than their receive buffers hold: the kernel drops
the rest at each socket. Then both go on (SIGCONT), a last error frame tells when each has read
what was queued (its one warning), and SIGTERM ends them. Every datagram of the burst is
counted by each node, read (``undecodable``) or dropped by the kernel (``kernel dropped``),
and the drops have their warning. A run without a flood counts 0.
"""

from __future__ import annotations

import json
import re
import signal
import subprocess
from pathlib import Path
from typing import Any

import pytest

from tests.helpers.netns import Netns, private_netns
from tests.process.procs import PY, ROOT, Lines, popen_in, stop_process, wait_stopped

pytestmark = [pytest.mark.netns, pytest.mark.slow]

GROUP = "239.74.163.2"
BUS = ["-i", "udp_multicast", "-c", GROUP]
ECU_FLAGS = ["--controller", "fbl", "--timeout-factor", "10"]
PLANT_FLAGS = ["--road", "dry", "--speed-kmh", "50", "--actuator", "fast"]
PLANT_FLAGS += ["--pause-s", "0.3", "--command-timeout-factor", "10"]
#: Datagrams of the burst: a node's receive buffer (8 MiB granted for the 4 MiB asked,
#: ``vbus.busconfig.UDP_RCVBUF_BYTES``) holds some 11 000 one-byte datagrams (768 bytes each
#: on loopback).
BURST = 30_000
_KERNEL = re.compile(r"kernel dropped (\d+)")
_DROPPED = re.compile(r"rx dropped (\{[^}]*\})")
_SUMMARY_START = ("stopped: ", "finished: ", "max duration: ")


def _summary(lines: Lines, name: str) -> str:
    """The runner's summary line that ``name`` printed."""
    found = [line for line in lines.seen[name] if line.startswith(_SUMMARY_START)]
    assert len(found) == 1, lines.text(name)
    return found[0]


def _kernel_dropped(summary: str) -> int:
    found = _KERNEL.search(summary)
    assert found, f"no 'kernel dropped N' in: {summary}"
    return int(found[1])


def _send(ns: Netns, *args: str) -> int:
    """Run the flood sender in ``ns`` with ``args``; the datagrams of its burst."""
    sent = ns.run(
        [PY, "-m", "tests.process.flood_sender", GROUP, *args],
        capture_output=True, text=True, timeout=120, cwd=ROOT,
    )  # fmt: skip
    count: int = json.loads(sent.stdout.splitlines()[-1])["sent"]
    return count


def _start_pair(
    ns: Netns, lines: Lines, stops: int, results_path: Path
) -> tuple[subprocess.Popen[str], subprocess.Popen[str]]:
    """brake-ecu, then brake-plant running ``stops`` stops into ``results_path``, in ``ns``;
    their streams followed by ``lines`` (``ecu``, ``ecu-out``, ``plant``, ``plant-err``)."""
    ecu = popen_in(ns, [PY, "-m", "ecu", *BUS, *ECU_FLAGS])
    lines.follow("ecu", ecu.stderr)
    lines.follow("ecu-out", ecu.stdout)
    plant_cmd = [PY, "-m", "plant", *BUS, *PLANT_FLAGS, "--stops", str(stops)]
    plant = popen_in(ns, [*plant_cmd, "--results", str(results_path)])
    lines.follow("plant", plant.stdout)
    lines.follow("plant-err", plant.stderr)
    return ecu, plant


def _ended(
    lines: Lines,
    ecu: subprocess.Popen[str],
    plant: subprocess.Popen[str],
    results_path: Path,
    plant_exit: int,
) -> dict[str, Any]:
    """Once both have ended: their exit codes (the ECU's 0, it runs until stopped; the plant's
    ``plant_exit``), and the plant's results' ``wall``."""
    lines.close()
    assert ecu.returncode == 0, lines.text("ecu")  # (it runs until stopped)
    assert plant.returncode == plant_exit, lines.text("plant-err")
    wall: dict[str, Any] = json.loads(results_path.read_text())["wall"]
    return wall


def test_a_flood_while_stopped_is_counted_as_kernel_drops(tmp_path: Path) -> None:
    results_path = tmp_path / "results.json"
    lines = Lines()
    with private_netns() as ns:
        ecu, plant = _start_pair(ns, lines, 3, results_path)
        lines.wait_for("plant", r"^stop 1: ", timeout_s=60)  # both runners are running
        for proc in (ecu, plant):
            proc.send_signal(signal.SIGSTOP)
            wait_stopped(proc.pid)
        sent = _send(ns, "--count", str(BURST))
        for proc in (ecu, plant):
            proc.send_signal(signal.SIGCONT)
        _send(ns, "--error-frame")
        for name in ("ecu", "plant-err"):
            lines.wait_for(name, r"received error_frame \(", timeout_s=60)
        stop_process(plant, signal.SIGTERM)
        stop_process(ecu, signal.SIGTERM)
    wall = _ended(lines, ecu, plant, results_path, 143)
    assert sent == BURST

    ecu_summary = _summary(lines, "ecu")
    ecu_kernel = _kernel_dropped(ecu_summary)
    ecu_read = json.loads(_DROPPED.findall(ecu_summary)[-1].replace("'", '"'))["undecodable"]
    plant_kernel, plant_read = wall["rx_kernel_dropped"], wall["rx_dropped"]["undecodable"]
    assert plant_kernel == _kernel_dropped(_summary(lines, "plant-err"))
    print(f"sent {sent}: ecu read {ecu_read} dropped {ecu_kernel}, "
          f"plant read {plant_read} dropped {plant_kernel}")  # fmt: skip
    for name, read, dropped in (("ecu", ecu_read, ecu_kernel), ("plant", plant_read, plant_kernel)):
        # Every datagram of the burst was read or dropped by the kernel, and counted. The
        # kernel also drops a few of the nodes' own frames meanwhile (the first one to go on
        # sends into the other's full buffer, and into its own): those add to its drops.
        assert read < sent, (name, read, sent)
        assert dropped > 0, name
        assert sent <= read + dropped <= sent + 1_000, (name, read, dropped, sent)
    for name in ("ecu", "plant-err"):
        warned = [line for line in lines.seen[name] if "the kernel dropped" in line]
        assert len(warned) == 1, lines.text(name)
        assert "WARNING" in warned[0], warned


def test_a_run_without_flood_counts_no_kernel_drops(tmp_path: Path) -> None:
    results_path = tmp_path / "results.json"
    lines = Lines()
    with private_netns() as ns:
        ecu, plant = _start_pair(ns, lines, 1, results_path)
        plant.wait(timeout=120)
        stop_process(ecu, signal.SIGTERM)
    wall = _ended(lines, ecu, plant, results_path, 0)  # (the plant ran its stop to the end)
    assert wall["rx_kernel_dropped"] == 0, wall
    assert wall["frames_rx"] > 0
    assert _kernel_dropped(_summary(lines, "plant-err")) == 0
    assert _kernel_dropped(_summary(lines, "ecu")) == 0
    assert not any("the kernel dropped" in line for line in lines.seen["ecu"])
