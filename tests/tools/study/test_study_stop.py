"""A stop signal ends brake-study in one line, its workers ended, never a traceback.

Before, brake-study installed no handler: Ctrl-C was a ``KeyboardInterrupt`` traceback out of
the worker pool's wait, and a SIGTERM or SIGHUP ended it silently by their default action.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import pytest

from tools.study import matrix
from tools.study.cli import StudyStoppedError, run_all
from vbus.cli_common import StopRequest

HANG_GUARD_S = 120


def _specs() -> list[matrix.RunSpec]:
    return matrix.build_matrix(matrix.QUICK_CONFIG)[:4]


class MarkerStop(StopRequest):
    """Requested once a run (in this process or in a worker) has left a marker file."""

    def __init__(self, marker: Path) -> None:
        super().__init__()
        self._marker = marker
        self.signal_name = "SIGTERM"

    @property  # type: ignore[override]
    def requested(self) -> bool:
        return self._marker.exists()

    @requested.setter
    def requested(self, _value: bool) -> None:
        pass


def _marks_the_second(spec: matrix.RunSpec, seed: int, out: Path) -> tuple[str, int]:
    if spec.key == _specs()[1].key:
        (out / "stop").write_text("")
    return spec.key, seed


def test_a_stop_between_runs_starts_no_other_run(tmp_path: Path) -> None:
    stop = MarkerStop(tmp_path / "stop")
    with pytest.raises(StudyStoppedError, match=r"^stopped by SIGTERM after 2 of 4 runs$"):
        run_all(_specs(), 7, tmp_path, 1, run=_marks_the_second, stop=stop)


def test_a_stop_ends_the_pool_before_the_last_run(tmp_path: Path) -> None:
    stop = MarkerStop(tmp_path / "stop")
    with pytest.raises(StudyStoppedError, match=r"^stopped by SIGTERM after [0-9] of 4 runs$"):
        run_all(_specs(), 7, tmp_path, 2, run=_marks_the_second, stop=stop)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP])
def test_a_signal_mid_study_is_one_line_and_exit_1(tmp_path: Path, signum: int) -> None:
    out = tmp_path / "out"
    code = "import sys; from tools.study.cli import main; sys.exit(main(sys.argv[1:]))"
    env = {**os.environ, "BRAKE_INTERPRETED": "1"}
    # The default study lasts minutes: the signal comes long before its last run.
    argv = [sys.executable, "-c", code, "--out", str(out), "--workers", "2", "--no-figures"]
    proc = subprocess.Popen(
        argv,
        stdin=subprocess.DEVNULL,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
        # Python ignores SIGINT if it starts ignored (a background job of a shell).
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    assert proc.stderr is not None
    first = proc.stderr.readline()
    assert "runs on 2 worker(s)" in first, first
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=HANG_GUARD_S)
    finally:
        proc.kill()
    name = signal.Signals(signum).name
    assert proc.returncode == 1, err
    assert "Traceback" not in err
    lines = [line for line in err.replace("\r", "\n").splitlines() if "stopped" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"brake-study: stopped by {name} after ")
    assert not (out / "results.json").exists()
