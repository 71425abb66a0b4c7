"""`tools.common.children.run_child`: a stop signal ends the child and what it started."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tools.common.children import run_child

GUARD_S = 60.0


def _gone(pid: int) -> bool:
    """The process no longer runs (gone, or a zombie waiting for its reaper)."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] == "Z"
    except FileNotFoundError:
        return True


def _wait_for(predicate: object, what: str) -> None:
    deadline = time.monotonic() + GUARD_S  # a guard against a hang, not a measured duration
    while not predicate():  # type: ignore[operator]
        assert time.monotonic() < deadline, what
        time.sleep(0.02)


def test_a_stop_signal_ends_the_child_and_the_process_it_started(tmp_path: Path) -> None:
    """A child that started a grandchild and waits for it: SIGTERM to the process running
    run_child under stop_signals_raise ends both. Before (subprocess.run), the child was
    killed and the grandchild ran on, orphaned."""
    pid_file = tmp_path / "grandchild.pid"
    grandchild = (
        f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(600)"
    )
    child = f"import subprocess, sys; subprocess.run([sys.executable, '-c', {grandchild!r}])"
    runner = f"""
import sys
from tools.common.children import run_child
from vbus.cli_common import StopSignalError, stop_signals_raise
with stop_signals_raise():
    try:
        run_child([sys.executable, "-c", {child!r}], grace_s=2.0)
    except StopSignalError:
        sys.exit(3)
sys.exit(0)
"""
    proc = subprocess.Popen([sys.executable, "-c", runner], env={**os.environ})
    try:
        _wait_for(lambda: pid_file.exists() and pid_file.read_text(), "the grandchild started")
        grandchild_pid = int(pid_file.read_text())
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=GUARD_S) == 3
        _wait_for(lambda: _gone(grandchild_pid), "the grandchild was ended")
    finally:
        proc.kill()
        if pid_file.exists() and pid_file.read_text():
            with contextlib.suppress(ProcessLookupError):
                os.kill(int(pid_file.read_text()), signal.SIGKILL)


def test_run_child_returns_and_checks_the_exit_code() -> None:
    failing = [sys.executable, "-c", "import sys; sys.exit(4)"]
    assert run_child([sys.executable, "-c", "pass"]).returncode == 0
    assert run_child(failing).returncode == 4
    with pytest.raises(subprocess.CalledProcessError) as raised:
        run_child(failing, check=True)
    assert raised.value.returncode == 4
