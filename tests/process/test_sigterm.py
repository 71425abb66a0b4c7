"""SIGTERM to the real ``brake-plant`` and ``brake-ecu`` processes mid-stop: complete logs.

Both commands run over udp_multicast in a private network namespace, each with ``--log``. The
plant brakes on ice from 80 km/h (a stop of about ten seconds); once the ECU reports ACTIVE the
plant gets SIGTERM, then, once the ECU has noticed it gone (FAULT on the receive timeout), the
ECU gets SIGTERM. For each process: its exit code (the plant 143, 128 + SIGTERM; the ECU, which
runs until stopped, 0), its log reads back whole with :class:`can.LogReader`, it holds as many
frames as the process reported (``rx N, tx M`` on stderr), and it reaches the end of the
traffic: every frame the other side logged as received from it is among its own sent frames, in
order, up to the last one.
"""

from __future__ import annotations

import signal
import time
from pathlib import Path

import can
import pytest

from tests.helpers.netns import private_netns
from tests.process.procs import PY, Lines, popen_in, read_log, stop_process, summary_counts

pytestmark = pytest.mark.netns

BUS = ["-i", "udp_multicast", "-c", "239.74.163.2"]
# Tolerant receive timeouts on both sides: a host stall (50-160 ms on this kind of machine,
# see tests/process/test_two_processes_udp.py) must not put the ECU in FAULT before the plant
# is stopped, or the FAULT the test waits for could be an earlier one (and the ECU would be
# stopped before the plant's last frames reached it). 250 ms of silence is still quick.
ECU_FLAGS = ["--controller", "fbl", "--timeout-factor", "25"]
PLANT_FLAGS = ["--road", "icy", "--speed-kmh", "80", "--actuator", "fast"]
PLANT_FLAGS += ["--command-timeout-factor", "10"]


def _wait_file_size(path: Path, size: int, timeout_s: float) -> None:
    """Poll until ``path`` holds at least ``size`` bytes (a writer flushing mid-run)."""
    deadline = time.monotonic() + timeout_s
    while not (path.exists() and path.stat().st_size >= size):
        assert time.monotonic() < deadline, f"{path.name} did not reach {size} B in {timeout_s} s"
        time.sleep(0.02)


def _key(msg: can.Message) -> tuple[int, bytes]:
    return msg.arbitration_id, bytes(msg.data)


def _check_log(name: str, path: Path, stderr_text: str) -> list[can.Message]:
    """The log reads back whole and holds exactly the frames the process reported."""
    logged = read_log(path)
    rx, tx = summary_counts(stderr_text)
    assert len(logged) == rx + tx, (name, len(logged), rx, tx)
    assert sum(m.is_rx for m in logged) == rx, name
    assert tx > 0 and rx > 0, (name, rx, tx)
    if path.suffix == ".log":
        assert path.read_text().endswith("\n"), f"{name}: torn last line"
    return logged


def _check_reaches_the_end(name: str, own: list[can.Message], peer: list[can.Message]) -> None:
    """Every frame ``peer`` logged as received is in ``own``'s sent frames, in order.

    The peer's frames arrive after they were sent (one realtime clock for both processes), so
    each one must match a sent frame of ours stamped no later than its arrival; the peer's last
    received frame is then found at or before the end of our log: nothing is missing at the end.
    """
    sent = [m for m in own if not m.is_rx]
    received = [m for m in peer if m.is_rx]
    assert received, f"the peer of {name} received nothing from it"
    i = 0
    for msg in received:
        while i < len(sent) and _key(sent[i]) != _key(msg):
            i += 1
        assert i < len(sent), (
            f"{name}'s log lacks {msg} that its peer received (log ends at "
            f"{max(m.timestamp for m in own):.6f})"
        )
        assert sent[i].timestamp <= msg.timestamp, (sent[i], msg)
        i += 1
    assert max(m.timestamp for m in own) >= sent[i - 1].timestamp


@pytest.mark.parametrize(
    "suffixes",
    [{"plant": ".log", "ecu": ".log"}, {"plant": ".blf", "ecu": ".log"}],
    ids=["candump", "plant-blf"],
)
def test_sigterm_mid_stop_leaves_complete_logs(tmp_path: Path, suffixes: dict[str, str]) -> None:
    logs = {name: tmp_path / f"{name}{suffix}" for name, suffix in suffixes.items()}
    lines = Lines()
    with private_netns() as ns:
        ecu = popen_in(ns, [PY, "-m", "ecu", *BUS, *ECU_FLAGS, "--log", str(logs["ecu"])])
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        plant_cmd = [PY, "-m", "plant", *BUS, *PLANT_FLAGS, "--log", str(logs["plant"])]
        plant = popen_in(ns, plant_cmd)
        lines.follow("plant", plant.stdout)
        lines.follow("plant-err", plant.stderr)
        # The plant stands parked until the ECU reports STANDBY, then brakes: ACTIVE is the
        # ECU controlling slip, seconds before this stop on ice can end.
        lines.wait_for("ecu", r"-> ACTIVE", timeout_s=30, new_only=True)
        # And a second or so into it: the ECU's candump log has been flushed twice (8 KiB of
        # buffered lines at a time, some 300 frames a second).
        _wait_file_size(logs["ecu"], 16 * 1024, timeout_s=10)
        stop_process(plant, signal.SIGTERM)
        # The ECU still runs: it logs the plant's last frames, then faults on their absence.
        lines.wait_for("ecu", r"-> FAULT \(faults [^)]*FaultRxTimeout", timeout_s=10, new_only=True)
        stop_process(ecu, signal.SIGTERM)
    lines.close()
    plant_err, ecu_err = lines.text("plant-err"), lines.text("ecu")
    assert plant.returncode == 143, plant_err
    assert ecu.returncode == 0, ecu_err  # (it runs until stopped)
    assert "stopped: 0 of 1 stops completed" in plant_err, plant_err
    # The stop it interrupted is reported, not dropped: not completed, and why.
    stop_lines = [line for line in lines.seen["plant"] if line.startswith("stop ")]
    assert len(stop_lines) == 1, stop_lines
    assert stop_lines[0].startswith("stop 1: NOT COMPLETED (stopped by SIGTERM): ")

    plant_log = _check_log("plant", logs["plant"], plant_err)
    ecu_log = _check_log("ecu", logs["ecu"], ecu_err)
    _check_reaches_the_end("plant", plant_log, ecu_log)
    _check_reaches_the_end("ecu", ecu_log, plant_log)
    # Stopped first, the plant logged up to its very last frame on the wire: the last one the
    # ECU (which outlived it) received, logged there at or after the plant sent it.
    plant_sent = [m for m in plant_log if not m.is_rx]
    assert _key([m for m in ecu_log if m.is_rx][-1]) == _key(plant_sent[-1])
    assert max(m.timestamp for m in ecu_log) >= plant_sent[-1].timestamp
