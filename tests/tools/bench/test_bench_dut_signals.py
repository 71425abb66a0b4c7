"""The benchmarks' processes under test (:mod:`tools.bench.duts`) stop cleanly on every stop
signal of the project (:data:`vbus.cli_common.STOP_SIGNALS`): a closed terminal (SIGHUP) or
Ctrl-\\ (SIGQUIT) ends one as SIGTERM does, its run over, its bus shut down, exit code 0.

Each is started on python-can's ``virtual`` bus (in its own process: no traffic anywhere) and
signalled once it is ready; no benchmark runs.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tools.bench.duts import ROLES
from vbus.cli_common import STOP_SIGNALS

ROOT = Path(__file__).resolve().parents[3]
DURATION_S = 60.0  # far longer than the test waits: only the signal can end it in time


def _started(role: str) -> subprocess.Popen[str]:
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "tools.bench.duts", role, "-i", "virtual"]
    cmd += ["-c", f"duts-{role}", "--duration-s", str(DURATION_S)]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, text=True, cwd=ROOT, env=env)
    assert proc.stdout is not None
    assert proc.stdout.readline().strip() == "ready"
    return proc


@pytest.mark.parametrize("role", ROLES)
@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_a_process_under_test_stops_cleanly_on_every_stop_signal(role: str, signum: int) -> None:
    proc = _started(role)
    try:
        proc.send_signal(signum)
        rc = proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        assert proc.stdout is not None
        proc.stdout.close()
    assert rc == 0, f"{role}: {signal.Signals(signum).name} ended it with exit {rc}"
