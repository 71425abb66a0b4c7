"""The runner's log on disk lags the run by at most 100 ms, and reads back while it is written.

A fake clock and a node that sends a frame every 10 ms: at each of its ticks the test reads the
log file as another process would after a SIGKILL of this one (a new reader of the file, the
writer never stopped) and finds every frame stamped at least horizon + flush period
(``LOG_HORIZON_S`` + ``LOG_FLUSH_PERIOD_NS`` = 100 ms) before the tick, in order. A BLF file is
read back with the right absolute timestamps (its header is rewritten at each flush); without
that, a killed BLF file holds its objects in one unwritten container, and its header's start
time is unset.
"""

from __future__ import annotations

import errno
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

import can
import pytest

from dbc.frame import Frame
from tests.vbus.clocked_bus import OFFSET_NS
from tests.vbus.wall_dummy_node import PingNode
from vbus.clock import FakeClock
from vbus.wall import LOG_FLUSH_PERIOD_NS, LOG_GONE, LOG_HORIZON_S, WallRunner, WallStats

MS = 1_000_000
BOUND_NS = round(LOG_HORIZON_S * 1e9) + LOG_FLUSH_PERIOD_NS


class QuietBus(can.BusABC):
    """Nothing to receive: ``recv(timeout)`` moves the fake clock by the timeout."""

    def __init__(self, clock: FakeClock) -> None:
        self._clock = clock
        super().__init__(channel="quiet")

    def recv(self, timeout: float | None = None) -> can.Message | None:
        assert timeout is not None
        self._clock.advance(round(timeout * 1e9))
        return None

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        pass

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        raise AssertionError("recv is overridden")


def _on_disk(path: Path) -> list[can.Message]:
    """What a reader finds in the file now (a torn last candump line left out)."""
    if path.suffix == ".log":
        text = path.read_text()
        whole = path.with_name("whole.log")
        whole.write_text(text[: text.rfind("\n") + 1])
        path = whole
    if path.stat().st_size == 0:
        return []
    with can.LogReader(str(path)) as reader:
        return list(reader)


@pytest.mark.parametrize("suffix", [".log", ".blf"])
def test_the_log_on_disk_is_never_more_than_100_ms_behind(tmp_path: Path, suffix: str) -> None:
    assert BOUND_NS == 100 * MS
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    log_path = tmp_path / f"run{suffix}"
    lags: list[int] = []

    class Checking(PingNode):
        def on_tick(self, now_ns: int) -> list[Frame]:
            sent = len(self.tick_times)  # frames sent so far, one per tick, stamped k * 10 ms
            if sent:
                stamps = [round(m.timestamp * 1e9) - OFFSET_NS for m in _on_disk(log_path)]
                # BLF stores times relative to a start truncated to the ms: ±1 ms.
                expected = [k * 10 * MS for k in range(len(stamps))]
                assert stamps == pytest.approx(expected, abs=1 * MS)
                newest_sent_ns = (sent - 1) * 10 * MS
                newest_on_disk_ns = stamps[-1] if stamps else -10 * MS
                lags.append(newest_sent_ns - newest_on_disk_ns)
            return super().on_tick(now_ns)

    node = Checking(period_ns=10 * MS)
    bus = QuietBus(clock)
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=1_000 * MS, poll_window_ns=0)
    runner.run()
    bus.shutdown()
    assert len(lags) == 99
    # What a kill at any tick would lose: less than 100 ms of the frames sent.
    assert max(lags) <= BOUND_NS, lags
    # ...and the flush is what bounds it: the lag reaches the horizon between flushes.
    assert max(lags) >= round(LOG_HORIZON_S * 1e9)
    with can.LogReader(str(log_path)) as reader:
        assert len(list(reader)) == 100  # closed at the end: every frame


@pytest.mark.parametrize("suffix", [".log", ".blf", ".asc"])
def test_a_log_on_a_full_disk_is_given_up_and_the_node_runs_on(tmp_path: Path, suffix: str) -> None:
    # /dev/full: every write that reaches the device fails with ENOSPC, as on a full disk.
    log_path = tmp_path / f"run{suffix}"
    log_path.symlink_to("/dev/full")
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS)
    bus = QuietBus(clock)
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=1_000 * MS, poll_window_ns=0)
    stats = runner.run()
    bus.shutdown()
    # The node was ticked and sent to the end: a full disk does not stop a brake.
    assert stats.stop_reason == "max duration"
    assert stats.ticks == stats.frames_tx == 100
    assert "No space left on device" in stats.log_error
    assert stats.log_unwritten == 100  # nothing ever reached the device: every record lost
    assert f"log failed ({stats.log_error}): 100 records not written" in stats.summary()


def test_records_flushed_before_the_log_fails_are_not_counted_lost(tmp_path: Path) -> None:
    # The disk fills after the first half second: what was flushed before is on disk.
    log_path = tmp_path / "run.log"
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    full_at_ns = 500 * MS
    swapped: list[int] = []
    files: list[Any] = []

    class FillingDisk(PingNode):
        def on_tick(self, now_ns: int) -> list[Frame]:
            writer = getattr(runner, "_writer", None)
            if now_ns >= full_at_ns and not swapped and writer is not None:
                # From now on the file's writes fail as a full disk's do.
                file = writer._writer.file
                files.append(file)
                swapped.append(len(_on_disk(log_path)))

                def full(*_args: object) -> int:
                    raise OSError(28, "No space left on device")

                file.write = full
                file.flush = full
            return super().on_tick(now_ns)

    node = FillingDisk(period_ns=10 * MS)
    bus = QuietBus(clock)
    runner = WallRunner(node, bus, clock, log_path, max_duration_ns=1_000 * MS, poll_window_ns=0)
    stats = runner.run()
    bus.shutdown()
    del files[0].write, files[0].flush  # the disk has room again: the test closes the file
    files[0].close()
    assert stats.ticks == stats.frames_tx == 100
    on_disk = len(_on_disk(log_path))
    assert on_disk == swapped[0] > 0  # nothing written after the disk filled, nothing unread
    assert stats.log_unwritten == 100 - on_disk  # every other record counted lost


def _run_logging(
    log_path: Path, on_tick_count: Callable[[int], object], duration_ms: int = 500, **runner: Any
) -> WallStats:
    """A ping node ticking every 10 ms for ``duration_ms`` on a quiet bus, logging to
    ``log_path``; ``on_tick_count`` does to the log what the test is about."""
    clock = FakeClock(realtime_offset_ns=OFFSET_NS)
    node = PingNode(period_ns=10 * MS, on_tick_count=on_tick_count)
    bus = QuietBus(clock)
    try:
        return WallRunner(
            node, bus, clock, log_path, max_duration_ns=duration_ms * MS, **runner
        ).run()
    finally:
        bus.shutdown()


@pytest.mark.parametrize("what", ["file", "directory", "replaced"])
def test_a_log_deleted_during_the_run_is_a_log_error_not_a_silent_loss(
    tmp_path: Path, what: str
) -> None:
    # A log deleted under the writer is a log_error (the tools: an error line, exit 1), not a
    # run that writes on into an unlinked file and ends as if logged.
    directory = tmp_path / "logs"
    directory.mkdir()
    log_path = directory / "run.log"

    def delete_at(ticks: int) -> None:
        if ticks != 20:
            return
        if what == "file":
            log_path.unlink()
        elif what == "directory":
            log_path.unlink()
            directory.rmdir()
        else:
            replacement = directory / "other.log"
            replacement.write_text("")
            replacement.replace(log_path)

    stats = _run_logging(log_path, delete_at)
    assert stats.stop_reason == "max duration" and stats.ticks == 50  # the node ran on
    assert stats.log_error == f"FileNotFoundError: [Errno 2] {LOG_GONE}"
    # At least every frame after the deletion; those before are in the unlinked file too.
    assert stats.log_unwritten >= 50 - 20


def test_a_log_deleted_in_the_last_flush_period_is_found_at_the_end(tmp_path: Path) -> None:
    log_path = tmp_path / "run.log"
    stats = _run_logging(log_path, lambda n: n == 10 and log_path.unlink(), duration_ms=100)
    assert stats.log_error  # by the flush after the tick, or else by the end's check
    assert LOG_GONE in stats.log_error


def _sent_seqs(path: Path) -> list[int]:
    """The sequence numbers (``PingNode``: bytes 0-1) of the frames in a closed log."""
    with can.LogReader(str(path)) as reader:
        return [msg.data[0] | msg.data[1] << 8 for msg in reader]


@pytest.mark.parametrize("rotation", ["renamed", "renamed and recreated"])
def test_a_log_renamed_during_the_run_keeps_every_record(
    tmp_path: Path, rotation: str, caplog: pytest.LogCaptureFixture
) -> None:
    # ``mv run.log keep.log``, or logrotate's "create" (rename, then a new empty file at the
    # path): the file being written still exists under its new name, nothing is lost; the
    # path's changed (device, inode) does not give the log up (no log_error, no record only
    # counted).
    log_path = tmp_path / "run.log"
    kept = tmp_path / "keep.log"

    def rotate_at(ticks: int) -> None:
        if ticks == 20:
            log_path.rename(kept)
            if rotation == "renamed and recreated":
                log_path.write_text("")

    stats = _run_logging(log_path, rotate_at, poll_window_ns=0)
    assert stats.stop_reason == "max duration" and stats.ticks == stats.frames_tx == 50
    assert stats.log_error == "" and stats.log_unwritten == 0
    assert _sent_seqs(kept) == list(range(50))  # every frame, in order, in the renamed file
    if rotation == "renamed and recreated":
        assert log_path.read_text() == ""  # the new file is not ours: left alone
    else:
        assert not log_path.exists()
    moved = [r for r in caplog.records if "still writing" in r.getMessage()]
    assert len(moved) == 1  # said once, not at every flush


def test_a_path_that_cannot_be_stat_ed_does_not_drop_the_log(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # A transient failure to stat the path (EIO, EACCES on a directory whose permissions are
    # being changed) says nothing about the file being written.
    log_path = tmp_path / "run.log"
    real_stat = os.stat
    failing = [False]

    def flaky_stat(path: Any, *args: Any, **kwargs: Any) -> os.stat_result:
        if failing[0] and os.fspath(path) == os.fspath(log_path):
            raise OSError(errno.EIO, "Input/output error", os.fspath(path))
        return real_stat(path, *args, **kwargs)

    def fail_between(ticks: int) -> None:
        failing[0] = 10 <= ticks < 30

    monkeypatch.setattr(os, "stat", flaky_stat)
    stats = _run_logging(log_path, fail_between)
    assert stats.log_error == "" and stats.log_unwritten == 0
    assert _sent_seqs(log_path) == list(range(50))


def test_a_log_with_another_link_left_is_not_gone(tmp_path: Path) -> None:
    # ``ln run.log keep.log; rm run.log``: the file is still reachable by its other name.
    log_path = tmp_path / "run.log"
    kept = tmp_path / "keep.log"

    def relink_at(ticks: int) -> None:
        if ticks == 20:
            os.link(log_path, kept)
            log_path.unlink()

    stats = _run_logging(log_path, relink_at)
    assert stats.log_error == "" and stats.log_unwritten == 0
    assert _sent_seqs(kept) == list(range(50))
