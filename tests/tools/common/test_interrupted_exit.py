"""Exit codes of an interrupted run, every tool alike (``vbus.cli_common``): a run that a stop
signal ended, what it had saved, is 128 + the signal (130 SIGINT, 143 SIGTERM); one that also
failed is exit 1; one that ended by itself is 0, and so is brake-ecu without ``--duration-s``
stopped by a signal (it runs until stopped: the end asked for).

brake-ecu in this process on python-can's ``virtual`` bus; the signal is a real one, sent by
this process to itself as the runner starts (caught by the CLI's handler). The other tools'
interrupted exits are tested with them: ``tests/process/test_signals.py`` (a node's process),
``test_sigterm.py`` (brake-ecu and brake-plant processes), ``tests/tools/nodes/
test_plant_cli_results.py``, ``tests/tools/jitter/test_jitter_bus_interrupted.py``,
``test_jitter_workers.py``, ``test_jitter_dask_stop.py``, ``tests/tools/study/test_study_stop.py``,
``tests/process/test_study_realtime_netns.py``, ``tests/tools/bench/test_bench_stop.py``.
"""

from __future__ import annotations

import os
import signal
import threading
import time
from pathlib import Path

import pytest

import vbus.cli_common
import vbus.wall
from tools.nodes import ecu_cli
from vbus.cli_common import StopRequest, StopSignalError, interrupted_exit_code


def test_the_code_is_128_plus_the_signal() -> None:
    assert [interrupted_exit_code(n) for n in ("SIGINT", "SIGTERM", "SIGHUP", "SIGQUIT")] == [
        130,
        143,
        129,
        131,
    ]
    stop = StopRequest()
    assert stop.interrupted_exit_code is None  # no stop
    stop.request()
    assert stop.interrupted_exit_code is None  # a stop asked for by code: no signal
    signalled = StopRequest()
    signalled.request("SIGTERM")
    assert signalled.interrupted_exit_code == 143
    assert StopSignalError(signal.SIGINT).exit_code == 130


def _signalled_runner(
    signum: int | None, after_s: float = 0.0, after_tx: int = 0
) -> type[vbus.wall.WallRunner]:
    """The wall-clock runner, ``signum`` sent to this process ``after_s`` into its run, or once
    it has sent ``after_tx`` frames (not by time: a loaded host can stall the run's start for
    longer than any delay chosen here)."""

    class Runner(vbus.wall.WallRunner):
        def _signal_after_tx(self) -> None:
            for _ in range(10_000):  # at most 10 s (a run that never sends fails its test)
                if self.stats.frames_tx >= after_tx:
                    break
                time.sleep(0.001)
            os.kill(os.getpid(), signum)  # type: ignore[arg-type]

        def run(self) -> vbus.wall.WallStats:
            timer: threading.Thread | None = None
            if signum is not None and after_tx:
                timer = threading.Thread(target=self._signal_after_tx)
                timer.start()
            elif signum is not None and after_s == 0.0:
                os.kill(os.getpid(), signum)
            elif signum is not None:
                timer = threading.Timer(after_s, os.kill, (os.getpid(), signum))
                timer.start()
            try:
                return super().run()
            finally:
                if timer is not None:
                    timer.join()

    return Runner


@pytest.mark.parametrize(
    ("signum", "expected"), [(signal.SIGINT, 130), (signal.SIGTERM, 143), (None, 0)]
)
def test_brake_ecu_interrupted_exits_128_plus_the_signal(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    signum: int | None,
    expected: int,
) -> None:
    monkeypatch.setattr(vbus.cli_common, "WallRunner", _signalled_runner(signum))
    log = tmp_path / "ecu.log"
    argv = ["-i", "virtual", "-c", f"interrupted-{signum}", "--log", str(log)]
    rc = ecu_cli.main([*argv, "--duration-s", "0.2"])
    err = capsys.readouterr().err
    assert rc == expected, err
    assert ("stopped: " if signum is not None else "max duration: ") in err
    assert log.is_file()


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_brake_ecu_without_a_duration_stopped_by_a_signal_exits_0(
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
    signum: int,
) -> None:
    # It runs until it is stopped, as candump does: the signal is the end it was asked for.
    monkeypatch.setattr(vbus.cli_common, "WallRunner", _signalled_runner(signum, 0.2))
    log = tmp_path / "ecu.log"
    rc = ecu_cli.main(["-i", "virtual", "-c", f"until-stopped-{signum}", "--log", str(log)])
    err = capsys.readouterr().err
    assert rc == 0, err
    assert "stopped: " in err
    assert log.is_file()


def test_an_interrupted_run_that_failed_too_is_exit_1(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    # The signal once the ECU has sent frames, which its log fails to write.
    monkeypatch.setattr(
        vbus.cli_common, "WallRunner", _signalled_runner(signal.SIGTERM, after_tx=3)
    )
    log = tmp_path / "ecu.log"
    log.symlink_to("/dev/full")  # every write fails with ENOSPC, as on a full disk
    argv = ["-i", "virtual", "-c", "interrupted-full", "--log", str(log), "--duration-s", "5"]
    rc = ecu_cli.main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 1
    assert any(line.startswith("stopped: ") for line in err), err  # (the signal ended it)
    assert err[-1].startswith(f"brake-ecu: error: --log {log}: "), err


@pytest.mark.parametrize(("body_code", "expected"), [(0, 130), (143, 130), (1, 1)])
def test_a_second_signal_sets_the_exit_code_unless_the_run_failed(
    capsys: pytest.CaptureFixture[str], body_code: int, expected: int
) -> None:
    # SIGTERM then SIGINT while the body runs: the second one's 128 + SIGINT, but a body that
    # failed (its error line written, exit 1) stays exit 1, as an exception does.
    def body(stop: StopRequest) -> int:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.requested and stop.second_signal_name == "SIGINT"
        return body_code

    assert vbus.cli_common.run_cli(body, configure_logging=False, prog="tool") == expected
    said = capsys.readouterr().err
    assert ("tool: SIGINT after SIGTERM: exit 130" in said) == (expected == 130), said
