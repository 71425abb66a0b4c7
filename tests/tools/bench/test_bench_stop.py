"""A stop signal ends brake-bench in one line, nothing written, never a traceback.

Before, Ctrl-C was a ``KeyboardInterrupt`` traceback, and SIGTERM or SIGHUP ended it by their
default action without a word (and left the ``brake-study`` of row 6 running, orphaned).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

HANG_GUARD_S = 120


@pytest.mark.parametrize(
    "signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: signal.Signals(s).name
)
def test_a_signal_mid_bench_is_one_line_and_exit_1(tmp_path: Path, signum: int) -> None:
    code = "import sys; from tools.bench.cli import main; sys.exit(main(sys.argv[1:]))"
    # Rows 1-2 with this many repeats last minutes: the signal comes long before their end.
    argv = [
        sys.executable,
        "-c",
        code,
        "--only",
        "sim",
        "--repeats",
        "1000",
        "--out",
        str(tmp_path),
    ]
    proc = subprocess.Popen(
        argv,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "BRAKE_INTERPRETED": "1"},
        # Python ignores SIGINT if it starts ignored (a background job of a shell).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    first = proc.stderr.readline()
    assert "rows 1-2" in first, first
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        proc.kill()
    assert proc.returncode == 1, err
    assert err.strip().splitlines() == [
        f"brake-bench: stopped by {signal.Signals(signum).name}: BENCHMARKS.md and "
        "benchmarks.json not written"
    ]
    assert list(tmp_path.iterdir()) == []
