"""A stop signal ends brake-bench in one line, nothing written, never a traceback.

Before, Ctrl-C was a ``KeyboardInterrupt`` traceback, and SIGTERM or SIGHUP ended it by their
default action without a word (and left the ``brake-study`` of row 6 running, orphaned).
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path

import pytest

from tests.helpers.cli import signalled_after_first_line

HANG_GUARD_S = 120


@pytest.mark.parametrize(
    "signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: signal.Signals(s).name
)
def test_a_signal_mid_bench_is_one_line_and_exit_128_plus_the_signal(
    tmp_path: Path, signum: int
) -> None:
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
    returncode, err = signalled_after_first_line(
        argv, signum, first_line_has="rows 1-2", timeout_s=HANG_GUARD_S
    )
    assert returncode == 128 + signum, err
    assert err.strip().splitlines() == [
        f"brake-bench: stopped by {signal.Signals(signum).name}: BENCHMARKS.md and "
        "benchmarks.json not written"
    ]
    assert list(tmp_path.iterdir()) == []
