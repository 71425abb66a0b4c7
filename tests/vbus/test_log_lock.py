"""Two runs given one log file: the second is refused, the first's log left whole.

Before, each opened the file with ``open(path, "w")``: the second truncated it while the first
wrote on at its own offset, so the file held the second run's frames, then NUL bytes, then the
first run's later frames, which ``can.LogReader`` refused (``could not convert string to float:
'\\x00...'``); both runs ended with exit code 0 and no word of it.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import can
import pytest

from vbus.errors import VbusError
from vbus.log import LOG_SUFFIXES, open_log_writer

HANG_GUARD_S = 120


def _directory(tmp_path: Path, shared: bool) -> Path:
    """A directory of our own, or a shared one (sticky, world-writable: the checked path)."""
    directory = tmp_path / ("shared" if shared else "own")
    directory.mkdir()
    if shared:
        directory.chmod(0o1777)
    return directory


def _message(k: int) -> can.Message:
    return can.Message(timestamp=k * 0.01, arbitration_id=0x100 + k, data=bytes([k] * 8))


@pytest.mark.parametrize("suffix", sorted(LOG_SUFFIXES))
@pytest.mark.parametrize("shared", [False, True], ids=["own directory", "shared directory"])
def test_a_log_another_writer_holds_is_refused_and_left_whole(
    tmp_path: Path, suffix: str, shared: bool
) -> None:
    path = _directory(tmp_path, shared) / f"run{suffix}"
    first = open_log_writer(path)
    try:
        for k in range(5):
            first.on_message_received(_message(k))
        first.file.flush()
        size = path.stat().st_size
        with pytest.raises(VbusError, match=r"another process is writing this log"):
            open_log_writer(path)
        assert path.stat().st_size == size  # not truncated
        for k in range(5, 10):
            first.on_message_received(_message(k))
    finally:
        first.stop()
    with can.LogReader(str(path)) as reader:
        assert [m.arbitration_id for m in reader] == [0x100 + k for k in range(10)]
    second = open_log_writer(path)  # the first one closed it: free again, and truncated
    second.stop()
    with can.LogReader(str(path)) as reader:
        assert list(reader) == []


def test_a_second_node_on_the_same_log_is_one_error_line_and_exit_1(tmp_path: Path) -> None:
    path = tmp_path / "ecu.log"
    code = "import sys; from tools.nodes.ecu_cli import main; sys.exit(main(sys.argv[1:]))"
    argv = ["-i", "virtual", "-c", "lock", "--duration-s", "0.1", "--log", str(path)]
    holder = open_log_writer(path)  # the first run, still writing
    try:
        done = subprocess.run(
            [sys.executable, "-c", code, *argv],
            capture_output=True,
            text=True,
            timeout=HANG_GUARD_S,
            check=False,
            stdin=subprocess.DEVNULL,
        )
    finally:
        holder.stop()
    assert done.returncode == 1, done.stderr
    assert "Traceback" not in done.stderr
    # The error line alone: no summary of a run that never started.
    assert not [line for line in done.stderr.splitlines() if "ticks 0" in line], done.stderr
    assert done.stderr.strip().splitlines()[-1] == (
        f"brake-ecu: error: --log {path}: another process is writing this log (two runs "
        "logging into one file would destroy each other's frames); log elsewhere"
    )
