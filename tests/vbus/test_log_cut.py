"""A text log cut by a write failure ends at a complete record, and reads back.

A full disk takes part of a buffer: the file then ends mid-line, and a reader refuses the whole
file (python-can's ``LogReader`` raises at the torn line; a torn ASC line may even parse as a
wrong frame). :class:`vbus.log.TimeOrderedLog` cuts a text log back to the end of its last
successful flush when the file fails, so the file holds exactly the records the runner does not
count as unwritten. :func:`vbus.log.read_messages` reads a file whose last line is unterminated
(a reader racing the writer, a SIGKILL between two of the buffer's spills) without that line,
and stays strict for any other line.
"""

from __future__ import annotations

import errno
import io
import logging
import subprocess
import sys
from pathlib import Path
from typing import Any

import can
import pytest

from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.test_log_flush import QuietBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.errors import VbusError
from vbus.log import TimeOrderedLog, open_log_writer, read_log, read_messages
from vbus.wall import WallRunner

MS = 1_000_000
REPO = Path(__file__).resolve().parents[2]


class _FillingRaw(io.FileIO):
    """A file whose disk is full past ``room`` bytes: a write takes what fits, then ENOSPC."""

    room = 1 << 62

    def write(self, data: Any) -> int:
        left = self.room - self.tell()
        if left <= 0:
            raise OSError(errno.ENOSPC, "No space left on device")
        return super().write(bytes(data[:left]))


def _filling_open(monkeypatch: pytest.MonkeyPatch, files: list[_FillingRaw]) -> None:
    """Make the log writer's file a :class:`_FillingRaw` (buffered and text-wrapped as
    ``open`` does)."""
    import vbus.log

    real_open = open

    def fake_open(path: Any, mode: str = "r", **kwargs: Any) -> Any:
        opener = kwargs.pop("opener", None)
        if opener is None or "w" not in mode:
            return real_open(path, mode, opener=opener, **kwargs)
        raw = _FillingRaw(opener(path, 0), "w", closefd=True)
        files.append(raw)
        buffered = io.BufferedWriter(raw)
        if "b" in mode:
            return buffered
        return io.TextIOWrapper(buffered, encoding=kwargs.get("encoding"))

    monkeypatch.setattr(vbus.log, "open", fake_open, raising=False)


def _read_both(path: Path) -> tuple[list[int], list[int]]:
    """The records' sequence numbers (the ping's first two bytes) by read_log and by
    python-can's LogReader."""
    ours = [f.data[0] | f.data[1] << 8 for _, f in read_log(path)]
    with can.LogReader(str(path)) as reader:
        theirs = [m.data[0] | m.data[1] << 8 for m in reader]
    return ours, theirs


@pytest.mark.parametrize("suffix", [".log", ".asc"])
@pytest.mark.parametrize("room", [1500, 4000, 4321])
def test_a_log_the_disk_fills_mid_run_ends_at_its_last_flushed_record(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, suffix: str, room: int
) -> None:
    files: list[_FillingRaw] = []
    _filling_open(monkeypatch, files)
    path = tmp_path / f"run{suffix}"
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=2 * MS)
    bus = QuietBus(clock)

    def fill(_count: int) -> None:
        if files:
            files[0].room = room  # the disk fills once the run has started

    node.on_tick_count = fill
    runner = WallRunner(node, bus, clock, path, max_duration_ns=1_000 * MS, poll_window_ns=0)
    stats = runner.run()
    bus.shutdown()
    assert "No space left on device" in stats.log_error
    assert path.stat().st_size <= room
    assert path.read_bytes().endswith(b"\n") or path.stat().st_size == 0
    ours, theirs = _read_both(path)
    # Every record the runner does not count as lost is in the file, in order, and no other.
    assert ours == theirs == list(range(stats.frames_tx - stats.log_unwritten))


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_a_log_whose_closing_write_fails_is_cut_at_its_last_flush(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, suffix: str
) -> None:
    files: list[_FillingRaw] = []
    _filling_open(monkeypatch, files)
    path = tmp_path / f"run{suffix}"
    ordered = TimeOrderedLog(open_log_writer(path), horizon_s=0.0)
    for seq in range(50):
        ordered(can.Message(timestamp=1.0 + seq / 100, arbitration_id=0x100, data=[seq, 0, 0]))
    ordered.flush(10.0)
    flushed = path.stat().st_size
    for seq in range(50, 200):
        ordered(can.Message(timestamp=1.0 + seq / 100, arbitration_id=0x100, data=[seq, 0, 0]))
    files[0].room = flushed + 1000  # part of the last records fit
    with pytest.raises(OSError):
        ordered.stop()
    ordered.abandon()  # (as the runner does after a failed stop: nothing more happens)
    assert path.stat().st_size == flushed
    assert _read_both(path) == (list(range(50)), list(range(50)))


def test_a_log_that_stops_cleanly_is_not_cut(tmp_path: Path) -> None:
    path = tmp_path / "run.log"
    ordered = TimeOrderedLog(open_log_writer(path), horizon_s=0.0)
    for seq in range(30):
        ordered(can.Message(timestamp=1.0 + seq / 100, arbitration_id=0x100, data=[seq, 0, 0]))
        if seq == 10:
            ordered.flush(10.0)
    ordered.stop()
    assert _read_both(path) == (list(range(30)), list(range(30)))


GOOD_LOG = b"(1.000000) vcan0 100#000000\n(1.010000) vcan0 100#010000\n"


@pytest.mark.parametrize(
    ("suffix", "content", "frames"),
    [
        (".log", GOOD_LOG + b"(1.02", 2),
        (".log", GOOD_LOG + b"(1.020000) vcan0 100#0200", 2),
        (
            ".asc",
            b"date Tue Dec 22 03:27:39.995 2026\nbase hex  timestamps absolute\n"
            b"internal events logged\nBegin Triggerblock Tue Nov 14 22:13:20.0 2023\n"
            b" 0.000000 Start of measurement\n 0.000000 1  100             Tx   d 3 00 00 00\n"
            b" 0.000333 1  100             Tx   d 8 01 00 00 00 00 00 00 0",  # parses, wrongly
            1,
        ),
    ],
)
def test_an_unterminated_last_line_is_read_as_not_there(
    tmp_path: Path, caplog: pytest.LogCaptureFixture, suffix: str, content: bytes, frames: int
) -> None:
    path = tmp_path / f"cut{suffix}"
    path.write_bytes(content)
    with caplog.at_level(logging.WARNING, logger="vbus.log"):
        assert len(read_messages(path)) == frames
        assert len(read_log(path)) == frames
    assert f"{path}: its last line has no line end (cut off mid-write" in caplog.text
    assert "or a writer that ends without one): ignored" in caplog.text


@pytest.mark.parametrize(
    ("name", "content"),
    [
        ("bad.log", b"(1.000000) vcan0 100#00\nnot candump\n(1.020000) vcan0 100#0200"),
        ("one.log", b"not candump at all"),  # no complete line: the line is all there is
    ],
)
def test_only_an_unterminated_last_line_after_complete_ones_is_forgiven(
    tmp_path: Path, name: str, content: bytes
) -> None:
    path = tmp_path / name
    path.write_bytes(content)
    with pytest.raises(VbusError, match="not a candump -L log"):
        read_log(path)


_FSIZE_RUN = """
import resource, sys
from pathlib import Path
resource.setrlimit(resource.RLIMIT_FSIZE, ({limit}, {limit}))
from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.test_log_flush import QuietBus
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.wall import WallRunner
clock = FakeClock(realtime_offset_ns=OFFSET_NS)
bus = QuietBus(clock)
stats = WallRunner(PingNode(period_ns=333_333), bus, clock, Path(sys.argv[1]),
                   max_duration_ns=2_000_000_000, poll_window_ns=0).run()
print(stats.frames_tx, stats.log_unwritten, stats.log_error)
"""


@pytest.mark.parametrize("suffix", [".log", ".asc"])
def test_a_log_past_the_file_size_limit_reads_back(tmp_path: Path, suffix: str) -> None:
    # A real file on a real file system that stops taking bytes (RLIMIT_FSIZE: EFBIG, the
    # kernel writing what fits first), a 3000 frames/s node in a subprocess.
    limit = 50 * 1024
    path = tmp_path / f"run{suffix}"
    done = subprocess.run(
        [sys.executable, "-c", _FSIZE_RUN.format(limit=limit), str(path)],
        capture_output=True,
        text=True,
        cwd=REPO,
        check=True,
        timeout=120,
    )
    tx, unwritten, error = done.stdout.split(maxsplit=2)
    assert "File too large" in error
    assert 0 < path.stat().st_size <= limit
    ours, theirs = _read_both(path)
    assert ours == theirs == list(range(int(tx) - int(unwritten)))
    assert len(ours) > 500
