"""How much of its log a SIGKILLed ``brake-ecu`` (or ``brake-plant``) loses, against a
third-party recorder.

In a private network namespace: ``python -m can.logger`` records the udp_multicast bus, a
``brake-plant`` runs a long series of stops, and ``brake-ecu --log FILE`` is started, killed
with SIGKILL at a random moment, started again, and so on (``--role plant``: an ECU runs on,
and the plant is the one killed, each time once it has finished its first stop). Each killed
ECU's log is then compared with the recorder's log (the ECU's frames are the recorder's frames
whose channel is the ECU's echo marker, ``vbus<pid>x...``; the plant's are all the others; the
same with the roles swapped for ``--role plant``):

``lost_frames``
    Frames of the ECU's traffic (sent or received) that the recorder stamped between the
    ECU's first logged frame and the kill, and that are not in the ECU's log.
``tail_ms``
    The recorder's last frame of that traffic before the kill minus the ECU log's last frame.
``behind_alive_ms``
    The kill-independent figure: the recorder's stamp of the last frame the ECU sent (the
    last moment it is known to have been running) minus that of the first frame it sent that
    is missing from its log (0 if none is). The periodic flush bounds it by the log's horizon
    plus its flush period (100 ms), whatever the host does after that last frame (a stall
    before the kill only makes ``tail_ms`` longer, not this).

Run as a script to measure: ``python tests/process/sigkill_tail.py --kills 10`` (needs root).
"""

from __future__ import annotations

import argparse
import json
import queue
import random
import re
import signal
import struct
import subprocess
import sys
import time
from bisect import bisect_left
from collections import defaultdict
from dataclasses import asdict, dataclass
from datetime import datetime
from pathlib import Path
from typing import Any

import can
from can.io.blf import BLFParseError

from tests.helpers.netns import Netns, private_netns
from tests.process.procs import PY, ROOT, Lines

GROUP = "239.74.163.2"
BUS = ["-i", "udp_multicast", "-c", GROUP]
#: A long series of stops: traffic for as many ECUs as the kills need.
PLANT_FLAGS = ["--road", "icy", "--speed-kmh", "60", "--stops", "1000", "--pause-s", "0.5"]
PLANT_FLAGS += ["--wait-ecu-s", "0", "--actuator", "fast"]
ECU_FLAGS = ["--controller", "fbl"]
#: When the killed process is running: the ECU's first state change on stderr, the plant's first
#: stop on stdout.
RUNNING = {
    "ecu": ("", re.compile(r"-> (STANDBY|ACTIVE)")),
    "plant": ("-out", re.compile(r"^stop 1\b")),
}
#: Frames of the recorder and of the ECU's log are the same frame when their stamps are this
#: close (the ECU stamps what it sends before sending it; the recorder on arrival).
MATCH_S = 0.05


@dataclass
class KillResult:
    """What one SIGKILL cost (module docstring)."""

    suffix: str
    logged: int
    lost_frames: int
    tail_ms: float
    behind_alive_ms: float
    ecu_sent_before_kill: int


def asc_start_s(path: Path) -> float:
    """The absolute start of an ASC file's ``Begin Triggerblock`` line. Parsed here: python-can
    4.6 writes the milliseconds unpadded (58 ms as ``:40.58``) and reads them back as a
    fraction of a second, so its ``relative_timestamp=False`` is off by up to 0.9 s."""
    with path.open() as text:
        for line in text:
            if line.startswith("Begin Triggerblock "):
                stamp = line.split(" ", 2)[2].strip()  # e.g. "Sun Dec 20 14:22:40.58 2026"
                head, _, rest = stamp.rpartition(".")
                millis, year = rest.split(" ")
                seconds = datetime.strptime(f"{head} {year}", "%a %b %d %H:%M:%S %Y").timestamp()
                return seconds + int(millis) / 1000
    raise AssertionError(f"{path}: no Begin Triggerblock line")


def read_messages(path: Path) -> list[can.Message]:
    """The frames of a log with absolute timestamps (an ASC file's are made absolute)."""
    if path.suffix == ".asc":
        start_s = asc_start_s(path)
        with can.ASCReader(str(path), relative_timestamp=True) as reader:
            messages = list(reader)
        for msg in messages:
            msg.timestamp += start_s
        return messages
    with can.LogReader(str(path)) as reader:
        return list(reader)


def read_killed_log(path: Path) -> list[can.Message]:
    """The frames of a log its writer never closed; a candump file's torn last line (a kill in
    the middle of a write) is left out; a file that does not read back at all (a BLF file
    killed before its header reached the disk) has none."""
    if path.suffix == ".log":
        text = path.read_text()
        whole = text if text.endswith("\n") else text[: text.rfind("\n") + 1]
        path.with_suffix(".whole.log").write_text(whole)
        path = path.with_suffix(".whole.log")
    try:
        return read_messages(path)
    except (AssertionError, ValueError, struct.error, BLFParseError):
        return []  # (no ASC start line, a BLF header never written)


def _key(msg: can.Message) -> tuple[int, bytes]:
    return msg.arbitration_id, bytes(msg.data)


def compare(
    suffix: str, ecu_log: list[can.Message], recorded: list[can.Message], marker: str, kill_s: float
) -> KillResult:
    """One killed ECU's log against the recorder (module docstring)."""
    ours_all = [m for m in recorded if str(m.channel) == marker]
    assert ours_all, f"no frame of {marker} recorded"
    start_s = ours_all[0].timestamp  # the ECU's first frame: it was logging by then
    last_logged_s = max((m.timestamp for m in ecu_log), default=start_s)
    stamps: dict[tuple[int, bytes], list[float]] = defaultdict(list)
    for msg in ecu_log:
        stamps[_key(msg)].append(msg.timestamp)
    for values in stamps.values():
        values.sort()

    def in_log(msg: can.Message) -> bool:
        values = stamps.get(_key(msg), [])
        i = bisect_left(values, msg.timestamp - MATCH_S)
        return i < len(values) and values[i] <= msg.timestamp + MATCH_S

    window = [m for m in recorded if start_s <= m.timestamp <= kill_s]
    ours = [m for m in window if str(m.channel) == marker]
    assert ours, f"no frame of {marker} recorded before the kill"
    lost = [m for m in window if not in_log(m)]
    alive_s = ours[-1].timestamp
    missing_sent = [m for m in ours if not in_log(m)]
    behind_s = alive_s - missing_sent[0].timestamp if missing_sent else 0.0
    return KillResult(
        suffix=suffix,
        logged=len(ecu_log),
        lost_frames=len(lost),
        tail_ms=(window[-1].timestamp - last_logged_s) * 1e3,
        behind_alive_ms=behind_s * 1e3,
        ecu_sent_before_kill=len(ours),
    )


def _wait_line(lines: Lines, name: str, pattern: re.Pattern[str], timeout_s: float) -> None:
    """Until stream ``name`` prints a line matching ``pattern``, at most ``timeout_s`` in all
    (other streams' lines do not extend it, as they do :meth:`Lines.wait_for`'s)."""
    deadline = time.monotonic() + timeout_s
    while True:
        left = deadline - time.monotonic()
        assert left > 0, f"{name} printed no {pattern.pattern!r}: {lines.text(name)}"
        try:
            who, line = lines.queue.get(timeout=left)
        except queue.Empty:
            continue
        if line is None:
            assert who != name, f"{name} ended: {lines.text(name)}"
            continue
        lines.seen.setdefault(who, []).append(line)
        if who == name and pattern.search(line):
            return


def _popen(ns: Netns, args: list[str], python: str = PY) -> subprocess.Popen[str]:
    proc: subprocess.Popen[str] = ns.popen(
        [python, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=ROOT
    )
    return proc


def run_kills(
    tmp: Path,
    suffixes: list[str],
    kills: int,
    seed: int = 1,
    *,
    python: str = PY,
    cwd: Path = ROOT,
    role: str = "ecu",
) -> list[KillResult]:
    """``kills`` SIGKILLs per suffix of a ``brake-ecu --log`` at random moments (0.3-1.5 s
    after it reported STANDBY or ACTIVE); ``python``/``cwd``: which checkout's ECU to run.
    ``role="plant"``: the plant is the one killed, 0.3-1.5 s after its first stop, while an ECU
    runs on."""
    killed = (
        ["-m", "ecu", *BUS, *ECU_FLAGS] if role == "ecu" else ["-m", "plant", *BUS, *PLANT_FLAGS]
    )
    other = (
        ["-m", "plant", *BUS, *PLANT_FLAGS] if role == "ecu" else ["-m", "ecu", *BUS, *ECU_FLAGS]
    )
    stream, running = RUNNING[role]
    rng = random.Random(seed)
    traffic = tmp / "traffic.log"
    lines = Lines()
    kills_done: list[tuple[str, Path, str, float]] = []
    with private_netns() as ns:
        logger = _popen(ns, ["-m", "can.logger", *BUS, "-f", str(traffic)])
        lines.follow("logger", logger.stdout)
        lines.follow("logger-err", logger.stderr)
        lines.wait_for("logger", r"Started")
        peer = ns.popen(
            [python, *other],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            cwd=cwd,
        )
        lines.follow("peer", peer.stdout)
        lines.follow("peer-err", peer.stderr)
        for round_index in range(kills):
            for suffix in suffixes:
                name = f"{role}-{round_index}-{suffix[1:]}"
                path = tmp / f"{name}{suffix}"
                victim: subprocess.Popen[str] = ns.popen(
                    [python, *killed, "--log", str(path)],
                    stdout=subprocess.PIPE,
                    stderr=subprocess.PIPE,
                    text=True,
                    cwd=cwd,
                )
                lines.follow(name, victim.stderr)
                lines.follow(f"{name}-out", victim.stdout)
                _wait_line(lines, name + stream, running, timeout_s=60)
                time.sleep(rng.uniform(0.3, 1.5))
                kill_s = time.time()
                victim.send_signal(signal.SIGKILL)
                victim.wait(timeout=10)
                kills_done.append((suffix, path, f"vbus{victim.pid}x", kill_s))
        peer.send_signal(signal.SIGINT)
        peer.wait(timeout=30)
        logger.send_signal(signal.SIGINT)
        logger.wait(timeout=30)
    lines.close()
    recorded = read_messages(traffic)
    results = []
    for suffix, path, marker_prefix, kill_s in kills_done:
        markers = {str(m.channel) for m in recorded if str(m.channel).startswith(marker_prefix)}
        assert len(markers) == 1, (marker_prefix, markers)
        results.append(compare(suffix, read_killed_log(path), recorded, markers.pop(), kill_s))
    return results


def summarise(results: list[KillResult]) -> dict[str, dict[str, Any]]:
    """Worst and mean figures per suffix."""
    out: dict[str, dict[str, Any]] = {}
    for suffix in sorted({r.suffix for r in results}):
        rows = [r for r in results if r.suffix == suffix]
        out[suffix] = {
            "kills": len(rows),
            "worst_lost_frames": max(r.lost_frames for r in rows),
            "mean_lost_frames": sum(r.lost_frames for r in rows) / len(rows),
            "worst_tail_ms": max(r.tail_ms for r in rows),
            "worst_behind_alive_ms": max(r.behind_alive_ms for r in rows),
        }
    return out


def main() -> int:
    parser = argparse.ArgumentParser()
    parser.add_argument("--kills", type=int, default=5, help="kills per format")
    parser.add_argument("--seed", type=int, default=1)
    parser.add_argument("--checkout", type=Path, default=ROOT, help="whose brake-ecu to run")
    parser.add_argument("--role", choices=sorted(RUNNING), default="ecu", help="who is killed")
    parser.add_argument("--out", type=Path, required=True, help="a directory for the logs")
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)
    python = str(args.checkout / ".venv" / "bin" / "python")
    results = run_kills(
        args.out,
        [".log", ".asc", ".blf"],
        args.kills,
        args.seed,
        python=python,
        cwd=args.checkout,
        role=args.role,
    )
    for r in results:
        print(json.dumps(asdict(r)))
    print(json.dumps(summarise(results), indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
