"""A stop signal ends brake-study in one line, its workers ended, never a traceback.

Before, brake-study installed no handler: Ctrl-C was a ``KeyboardInterrupt`` traceback out of
the worker pool's wait, and a SIGTERM or SIGHUP ended it silently by their default action.
"""

from __future__ import annotations

import contextlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from tests.helpers.cli import signalled_after_first_line
from tools.study import matrix
from tools.study.runner import StudyStoppedError, run_all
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


def _marks_the_second_the_others_after_it(
    spec: matrix.RunSpec, seed: int, out: Path
) -> tuple[str, int]:
    """The second run leaves the marker; every other run ends only once it is there (a
    guard of 30 s), so no worker can be handed the last run before the stop is requested."""
    if spec.key != _specs()[1].key:
        deadline = time.monotonic() + 30.0
        while not (out / "stop").exists() and time.monotonic() < deadline:
            time.sleep(0.01)
    return _marks_the_second(spec, seed, out)


def test_a_stop_ends_the_pool_before_the_last_run(tmp_path: Path) -> None:
    """Two workers, the stop requested during the second run: the pool hands out no other run
    (the two under way ended, or finished, and one more at most), and says how far it got."""
    stop = MarkerStop(tmp_path / "stop")
    with pytest.raises(StudyStoppedError, match=r"^stopped by SIGTERM after [0-3] of 4 runs$"):
        run_all(_specs(), 7, tmp_path, 2, run=_marks_the_second_the_others_after_it, stop=stop)


@pytest.mark.parametrize(
    "signum", [signal.SIGINT, signal.SIGTERM, signal.SIGHUP], ids=lambda s: signal.Signals(s).name
)
def test_a_signal_mid_study_is_one_line_and_exit_128_plus_the_signal(
    tmp_path: Path, signum: int
) -> None:
    out = tmp_path / "out"
    code = "import sys; from tools.study.cli import main; sys.exit(main(sys.argv[1:]))"
    # The default study lasts minutes: the signal comes long before its last run.
    argv = [sys.executable, "-c", code, "--out", str(out), "--workers", "2", "--no-figures"]
    returncode, err = signalled_after_first_line(
        argv, signum, first_line_has="runs on 2 worker(s)", timeout_s=HANG_GUARD_S
    )
    name = signal.Signals(signum).name
    assert returncode == 128 + signum, err
    assert "Traceback" not in err
    lines = [line for line in err.replace("\r", "\n").splitlines() if "stopped" in line]
    assert len(lines) == 1, err
    assert lines[0].startswith(f"brake-study: stopped by {name} after ")
    assert "wrote partial results.json" in lines[0], err
    doc = json.loads((out / "results.json").read_text())  # the finished runs, marked partial
    assert doc["stopped_by"] == name and doc["runs_not_run"]


def test_a_signal_mid_realtime_study_ends_its_processes_in_one_line(tmp_path: Path) -> None:
    """--realtime waits for its plant process: the signal unwinds that wait (the process is
    killed) rather than end brake-study by its default action, which left the ECU and plant
    processes running, orphaned. (In a child process: before, the signal ended it.)"""
    pid_file = tmp_path / "pid"
    plant = (
        f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(600)"
    )
    code = f"""
import os, signal, subprocess, sys, threading, time
from tools.study import cli, realtime

def signal_once_started():
    while not os.path.exists({str(pid_file)!r}) or not open({str(pid_file)!r}).read():
        time.sleep(0.01)
    os.kill(os.getpid(), signal.SIGTERM)

def case_under_way(_args):
    threading.Thread(target=signal_once_started, daemon=True).start()
    # The plant process, waited for as run_real_case waits for it.
    subprocess.run([sys.executable, "-c", {plant!r}], check=False, timeout={HANG_GUARD_S},
                   stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    return 0

realtime.run = case_under_way
sys.exit(cli.main(["--realtime", "-i", "udp_multicast", "--out", {str(tmp_path / "out")!r}]))
"""
    done = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        timeout=HANG_GUARD_S,
        check=False,
        env={**os.environ, "BRAKE_INTERPRETED": "1"},
    )
    plant_pid = int(pid_file.read_text())
    try:
        assert done.returncode == 143, done.stderr  # (128 + SIGTERM)
        assert done.stderr.strip().splitlines() == [
            "brake-study: stopped by SIGTERM (no --realtime case had finished: nothing added)"
        ], done.stderr
        with pytest.raises(ProcessLookupError):  # killed and reaped
            os.kill(plant_pid, 0)
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.kill(plant_pid, signal.SIGKILL)  # an orphan of a failed run
