"""Helpers of the process tiers: read child processes' lines without blocking, decode logs."""

from __future__ import annotations

import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import IO, Any

import can
import cantools

from dbc import e2e
from dbc.database import load_database
from tests.helpers.e2e_reference import p01_crc
from tests.helpers.netns import Netns

ROOT = Path(__file__).resolve().parents[2]
DBC = ROOT / "dbc" / "brake.dbc"
PY = sys.executable
_SUMMARY = re.compile(r"rx (?P<rx>\d+), tx (?P<tx>\d+)")
_DRAINED = re.compile(r"drained at stop (\d+)")


class Lines:
    """Lines of several child streams in one queue (one reader thread per stream, joined)."""

    def __init__(self) -> None:
        self.queue: queue.Queue[tuple[str, str | None]] = queue.Queue()
        self.seen: dict[str, list[str]] = {}
        self._threads: list[threading.Thread] = []
        self._streams: list[IO[str]] = []

    def follow(self, name: str, stream: IO[str] | None) -> None:
        """Read ``stream`` in a thread: lines come as ``(name, line)``, EOF as ``(name, None)``."""
        assert stream is not None
        self.seen.setdefault(name, [])
        self._streams.append(stream)

        def pump() -> None:
            for line in stream:
                self.queue.put((name, line.rstrip("\n")))
            self.queue.put((name, None))

        thread = threading.Thread(target=pump, name=f"lines-{name}", daemon=True)
        thread.start()
        self._threads.append(thread)

    def wait_for(
        self, name: str, pattern: str, timeout_s: float = 30.0, *, new_only: bool = False
    ) -> str:
        """Block until stream ``name`` prints a line matching ``pattern``; return the line.
        A line already read counts too, unless ``new_only`` (then only one read from now)."""
        regex = re.compile(pattern)
        for line in [] if new_only else self.seen.get(name, []):
            if regex.search(line):
                return line
        while True:
            try:
                who, line = self.queue.get(timeout=timeout_s)
            except queue.Empty:
                what = "new " if new_only else ""
                raise AssertionError(
                    f"{name} printed no {what}{pattern!r} within {timeout_s} s"
                ) from None
            if line is None:
                if who == name:
                    raise AssertionError(f"{name} ended without printing {pattern!r}: {self.seen}")
                continue
            self.seen.setdefault(who, []).append(line)
            if who == name and regex.search(line):
                return line

    def close(self, timeout_s: float = 10.0) -> None:
        """Join the readers (their streams must be at EOF: processes ended) and drain."""
        for thread in self._threads:
            thread.join(timeout_s)
        for stream in self._streams:
            stream.close()
        while True:
            try:
                who, line = self.queue.get_nowait()
            except queue.Empty:
                break
            if line is not None:
                self.seen.setdefault(who, []).append(line)

    def text(self, name: str) -> str:
        """Everything stream ``name`` printed so far."""
        return "\n".join(self.seen.get(name, []))


def summary_counts(stderr_text: str) -> tuple[int, int]:
    """``(rx, tx)`` logged, from a runner summary line on stderr: ``rx`` counts the frames
    given to the node and those read at the stop (``drained at stop N``), both logged."""
    matches = list(_SUMMARY.finditer(stderr_text))
    assert matches, f"no runner summary in: {stderr_text}"
    line = stderr_text[matches[-1].start() :].split("\n", 1)[0]
    drained = _DRAINED.search(line)
    at_stop = int(drained[1]) if drained else 0
    return int(matches[-1]["rx"]) + at_stop, int(matches[-1]["tx"])


def read_log(path: Path) -> list[can.Message]:
    """All frames of a python-can log."""
    with can.LogReader(path) as reader:
        return list(reader)


def assert_decodes_and_passes_e2e(log_lines_file: Path, messages: Iterable[can.Message]) -> int:
    """``cantools decode`` reads every candump line; every protected frame passes E2E.

    Returns the number of frames checked.
    """
    with log_lines_file.open("rb") as stdin:
        out = subprocess.run(
            [PY, "-m", "cantools", "decode", str(DBC)],
            stdin=stdin,
            capture_output=True,
            text=True,
            check=True,
            timeout=120,
        ).stdout
    lines = [line for line in log_lines_file.read_text().splitlines() if line.strip()]
    decoded = [line for line in out.splitlines() if line.startswith("(")]
    assert len(decoded) == len(lines), "cantools decode did not echo every frame"
    assert "Unknown frame id" not in out
    assert "::" in out  # at least one message decoded with its name
    bad = [line for line in out.splitlines() if "error" in line.lower()]
    assert not bad, bad[:5]
    database = load_database()
    reference = cantools.database.load_file(str(DBC))
    checked = 0
    for msg in messages:
        message = reference.get_message_by_frame_id(msg.arbitration_id)
        data = bytes(msg.data)
        if message.name == "PLANT_STATE":
            continue
        data_id = int(message.dbc.attributes["E2E_DataID"].value)
        assert e2e.verify(database, msg.arbitration_id, data), msg
        # And the independent reference, so a CRC bug shared by codec and verify shows.
        # The CRC covers E2E_DataLength bytes (0 or unset: the whole message).
        length_attribute = message.dbc.attributes.get("E2E_DataLength")
        covered = (int(length_attribute.value) if length_attribute else 0) or len(data)
        assert data[0] == p01_crc(data_id, data[1:covered]), msg
        checked += 1
    return checked


def stop_process(proc: subprocess.Popen[Any], sig: int, timeout_s: float = 30.0) -> None:
    """Send ``sig`` and wait for the process to end."""
    proc.send_signal(sig)
    proc.wait(timeout=timeout_s)


def wait_stopped(pid: int, timeout_s: float = 10.0) -> None:
    """Wait until process ``pid`` is stopped (state T in /proc/PID/stat)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        stat = Path(f"/proc/{pid}/stat").read_text()
        if stat[stat.rindex(")") + 2] in "Tt":
            return
        time.sleep(0.001)
    raise AssertionError(f"process {pid} not stopped within {timeout_s} s")


def popen_in(ns: Netns, args: list[str]) -> subprocess.Popen[str]:
    """Start ``args`` in the network namespace ``ns``, from the checkout, output piped as text."""
    proc: subprocess.Popen[str] = ns.popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    return proc


@dataclass
class CandumpRun:
    """What :func:`plant_and_ecu_under_candump` leaves: the plant's completed process, the
    ECU's exit code and output, and candump's file."""

    plant: subprocess.CompletedProcess[str]
    ecu_returncode: int | None
    ecu_text: str
    dump_file: Path


def plant_and_ecu_under_candump(
    candump: str, dump_file: Path, bus: list[str], ecu_argv: list[str], plant_argv: list[str]
) -> CandumpRun:
    """``candump -L`` on the bus's channel, brake-ecu, then one brake-plant run to its end;
    the ECU and candump are stopped (SIGINT) whatever happens."""
    channel = bus[bus.index("-c") + 1]
    lines = Lines()
    with dump_file.open("w") as sink:
        dump = subprocess.Popen([candump, "-L", channel], stdout=sink, stderr=subprocess.PIPE)
        ecu = subprocess.Popen(
            [PY, "-m", "ecu", *bus, *ecu_argv],
            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT,
        )  # fmt: skip
        lines.follow("ecu", ecu.stderr)
        lines.follow("ecu-out", ecu.stdout)
        try:
            plant = subprocess.run(
                [PY, "-m", "plant", *bus, *plant_argv],
                capture_output=True, text=True, cwd=ROOT, timeout=120,
            )  # fmt: skip
        finally:
            stop_process(ecu, signal.SIGINT)
            stop_process(dump, signal.SIGINT)
            if dump.stderr is not None:
                dump.stderr.close()
    lines.close()
    return CandumpRun(plant, ecu.returncode, lines.text("ecu"), dump_file)
