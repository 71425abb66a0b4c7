"""SIGTERM/SIGINT to a process hosting a node: complete, cleanly closed log and exit code
128 + the signal (130 SIGINT, 143 SIGTERM: ``vbus.cli_common``)."""

from __future__ import annotations

import json
import os
import selectors
import signal
import subprocess
import sys
import time
from pathlib import Path
from types import FrameType
from typing import Any

import can
import pytest

from vbus.cli_common import REPEAT_WINDOW_S, StopRequest, _install_signal_handlers, run_cli

DUMMY = Path(__file__).resolve().parent.parent / "vbus" / "wall_dummy_node.py"


def _read_line(proc: subprocess.Popen[str], timeout_s: float) -> str:
    """One stdout line, waiting at most ``timeout_s`` (no fixed sleep)."""
    assert proc.stdout is not None
    with selectors.DefaultSelector() as selector:
        selector.register(proc.stdout, selectors.EVENT_READ)
        if not selector.select(timeout_s):
            proc.kill()
            pytest.fail(f"no output from the node within {timeout_s} s")
    return proc.stdout.readline()


@pytest.mark.parametrize(
    ("suffix", "signum"),
    [(".log", signal.SIGTERM), (".blf", signal.SIGTERM), (".asc", signal.SIGINT)],
)
def test_signal_leaves_a_complete_log_and_exit_128_plus_the_signal(
    tmp_path: Path, suffix: str, signum: signal.Signals
) -> None:
    log_path = tmp_path / f"node{suffix}"
    args = [sys.executable, str(DUMMY), "-i", "virtual", "-c", "solo", "--period-ms", "1"]
    args += ["--announce", "50", "--max-s", "60", "--log", str(log_path)]
    with subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        assert _read_line(proc, 30) == "ticks 50\n"
        proc.send_signal(signum)
        out, err = proc.communicate(timeout=30)
    assert proc.returncode == 128 + signum == {signal.SIGINT: 130, signal.SIGTERM: 143}[signum], err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["stop_reason"] == "stopped"
    assert report["tx"] >= 50
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert len(logged) == report["tx"]
    assert [bytes(m.data)[:2] for m in logged[:2]] == [b"\x00\x00", b"\x01\x00"]
    assert "ticks" in err  # the one-line summary on stderr


def test_bad_configuration_is_one_line_and_exit_1() -> None:
    proc = subprocess.run(
        [sys.executable, str(DUMMY), "-i", "no_such_adapter"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 1
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr
    assert "error: unknown CAN interface 'no_such_adapter'" in proc.stderr
    debug = subprocess.run(
        [sys.executable, str(DUMMY), "-i", "no_such_adapter", "--debug"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert debug.returncode == 1
    assert "Traceback" in debug.stderr


def _handler_with_clock(times: list[float]) -> tuple[StopRequest, Any]:
    """A stop request and the handler installed for it, reading the clock from ``times[0]``."""
    stop = StopRequest()
    previous = _install_signal_handlers(stop, clock=lambda: times[0])
    handler = signal.getsignal(signal.SIGTERM)
    for signum, old in previous.items():
        signal.signal(signum, old)
    return stop, handler


def test_the_same_signal_twice_at_once_is_one_request() -> None:
    # `timeout` sends SIGTERM to the process, then to its group: one request, not a second.
    now = [100.0]
    stop, handler = _handler_with_clock(now)
    assert callable(handler)
    handler(signal.SIGTERM, None)
    assert stop.requested and stop.signal_name == "SIGTERM"
    now[0] += REPEAT_WINDOW_S / 2
    handler(signal.SIGTERM, None)
    assert stop.exit_code is None
    now[0] += REPEAT_WINDOW_S
    handler(signal.SIGTERM, None)  # later: the user insists; noted, the body goes on
    assert stop.exit_code == 128 + signal.SIGTERM


@pytest.mark.parametrize("first", [signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT, signal.SIGINT])
def test_a_second_signal_never_cuts_the_body_short_a_third_exits(first: signal.Signals) -> None:
    now = [5.0]
    stop, handler = _handler_with_clock(now)
    assert callable(handler)
    handler(first, None)
    assert stop.requested and stop.signal_name == first.name
    second = signal.SIGINT if first != signal.SIGINT else signal.SIGTERM
    handler(second, None)  # no SystemExit: the logs and results are still being written
    assert stop.exit_code == 128 + second and stop.second_signal_name == second.name
    third = signal.SIGQUIT if first != signal.SIGQUIT else signal.SIGHUP
    with pytest.raises(SystemExit) as exc:
        handler(third, None)  # a third: the body does not stop, exit at once
    assert exc.value.code == 128 + third


def _deliver_inside(handler: Any, signum: int, at_line: int) -> bool:
    """Run ``handler(signum)`` and, at its ``at_line``-th executed line (counting the lines of
    :mod:`vbus.cli_common` it runs, e.g. in ``StopRequest.request``), run the handler of
    ``SIGTERM`` inside it, as CPython does when a signal arrives while a handler runs (its
    handlers nest). True if there was such a line."""
    cli_common = _install_signal_handlers.__code__.co_filename
    lines = [0]
    delivered = [False]

    def local(frame: FrameType, event: str, _arg: object) -> Any:
        if event == "line" and not delivered[0]:
            lines[0] += 1
            if lines[0] == at_line:
                delivered[0] = True
                sys.settrace(None)
                try:
                    handler(signal.SIGTERM, None)
                finally:
                    sys.settrace(calls)
        return local

    def calls(frame: FrameType, event: str, _arg: object) -> Any:
        return local if frame.f_code.co_filename == cli_common else None

    previous = sys.gettrace()
    sys.settrace(calls)
    try:
        handler(signum, None)
    finally:
        sys.settrace(previous)
    return delivered[0]


def test_a_second_signal_arriving_inside_the_first_ones_handler_is_never_lost() -> None:
    # A SIGTERM sent right after a SIGQUIT may run inside the SIGQUIT handler (CPython nests
    # handlers): wherever it lands, one of them is the request and the other the second signal.
    at_line = 1
    while True:
        stop, handler = _handler_with_clock([7.0])
        if not _deliver_inside(handler, signal.SIGQUIT, at_line):
            break
        assert stop.requested, at_line
        names = {stop.signal_name, stop.second_signal_name}
        assert names == {"SIGQUIT", "SIGTERM"}, (at_line, names)
        assert stop.exit_code == 128 + signal.Signals[stop.second_signal_name or ""], at_line
        at_line += 1
    assert at_line > 3  # the handler ran lines, each of which was interrupted once


def test_two_signals_sent_back_to_back_by_another_process_are_both_handled() -> None:
    # The real thing: `kill -QUIT PID; kill -TERM PID` from a shell, while this (main) thread
    # runs Python code. Before the handler recorded its signal first, 27 of 2000 such pairs
    # lost the second signal here (the SIGTERM handler ran inside the SIGQUIT one).
    pid = os.getpid()
    for attempt in range(500):
        stop = StopRequest()
        previous = _install_signal_handlers(stop)
        try:
            killer = subprocess.Popen(["/bin/sh", "-c", f"kill -QUIT {pid}; kill -TERM {pid}"])
            while killer.poll() is None:
                pass  # Python code running when the signals come: the handlers run here
            # Both are sent; one may still be pending on a loaded host: its handler runs in
            # this loop. Bounded, so that a signal really lost fails the assertion below.
            give_up = time.monotonic() + 2.0
            while stop.second_signal_name is None and time.monotonic() < give_up:
                pass
        finally:
            for signum, old in previous.items():
                signal.signal(signum, old)
        assert {stop.signal_name, stop.second_signal_name} == {"SIGQUIT", "SIGTERM"}, attempt


def _run_cli_with_a_second_signal_at(at_line: int) -> tuple[list[str], int]:
    """run_cli of a body stopped by SIGQUIT, with a SIGTERM at the ``at_line``-th line run_cli
    executes after the body: delivered to our handler if it is still installed ("ours"), else
    recorded as what it would be without us ("previous"). Returns that and the exit code."""
    lines = [0]
    delivered: list[str] = []
    body_done = [False]
    ours: list[Any] = []

    def body(stop: StopRequest) -> int:
        ours.append(signal.getsignal(signal.SIGTERM))
        handler = signal.getsignal(signal.SIGQUIT)
        assert callable(handler)
        handler(signal.SIGQUIT, None)  # the first signal: a stop
        body_done[0] = True
        return 0

    def local(frame: FrameType, event: str, _arg: object) -> Any:
        if event == "line" and body_done[0] and not delivered:
            lines[0] += 1
            if lines[0] == at_line:
                current = signal.getsignal(signal.SIGTERM)
                if current is ours[0]:
                    delivered.append("ours")
                    current(signal.SIGTERM, None)
                else:
                    delivered.append("previous")
        return local

    def calls(frame: FrameType, event: str, _arg: object) -> Any:
        return local if frame.f_code is run_cli.__code__ else None

    previous = sys.gettrace()
    sys.settrace(calls)
    try:
        code = run_cli(body, configure_logging=False)
    finally:
        sys.settrace(previous)
    return delivered, code


def test_a_second_signal_as_run_cli_returns_is_reported_or_takes_its_default_action() -> None:
    # A second signal at any line of run_cli after the body is done: either our handler notes
    # it and run_cli returns its exit code, or the handlers are back to what they were and it
    # takes its ordinary course (here: recorded); never noted and then dropped.
    at_line = 1
    while True:
        delivered, code = _run_cli_with_a_second_signal_at(at_line)
        if not delivered:
            break
        assert delivered == ["previous"] or code == 128 + signal.SIGTERM, (at_line, code)
        at_line += 1
    assert at_line > 2


def test_sighup_and_sigquit_are_handled_like_sigterm() -> None:
    stop, _ = _handler_with_clock([0.0])
    previous = _install_signal_handlers(stop)
    try:
        for signum in (signal.SIGINT, signal.SIGTERM, signal.SIGHUP, signal.SIGQUIT):
            assert callable(signal.getsignal(signum)), signum
    finally:
        for signum, old in previous.items():
            signal.signal(signum, old)


@pytest.mark.parametrize(
    ("suffix", "first", "second"),
    [
        (".blf", signal.SIGHUP, signal.SIGINT),
        (".log", signal.SIGQUIT, signal.SIGTERM),
        (".asc", signal.SIGTERM, signal.SIGQUIT),
    ],
)
def test_two_different_signals_still_leave_a_complete_log(
    tmp_path: Path, suffix: str, first: signal.Signals, second: signal.Signals
) -> None:
    log_path = tmp_path / f"node{suffix}"
    args = [sys.executable, str(DUMMY), "-i", "virtual", "-c", "solo", "--period-ms", "1"]
    args += ["--announce", "50", "--max-s", "60", "--log", str(log_path), "--linger-s", "2"]
    with subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) as proc:
        assert _read_line(proc, 30) == "ticks 50\n"
        proc.send_signal(first)
        # At once: while the first one's stop is under way, or while the body writes its
        # report (it takes 2 s to: the signal cannot come after it on a loaded host).
        proc.send_signal(second)
        out, err = proc.communicate(timeout=30)
    # (Both may be pending when Python runs its handlers, which it does in signal-number
    # order: either is then the first.)
    assert proc.returncode in (128 + first, 128 + second), err
    report = json.loads(out.strip().splitlines()[-1])
    assert report["stop_reason"] == "stopped"
    with can.LogReader(log_path) as reader:
        logged = list(reader)
    assert len(logged) == report["tx"]  # every frame sent is in the log: written whole
    assert (
        f"{second.name} after {first.name}: exit {128 + second}" in err
        or f"{first.name} after {second.name}: exit {128 + first}" in err
    ), err


def test_a_log_on_a_full_disk_ends_with_one_error_line_after_the_whole_run(
    tmp_path: Path,
) -> None:
    log_path = tmp_path / "node.log"
    log_path.symlink_to("/dev/full")  # every write fails with ENOSPC, as on a full disk
    args = [sys.executable, str(DUMMY), "-i", "virtual", "-c", "solo", "--period-ms", "1"]
    args += ["--max-s", "0.5", "--log", str(log_path)]
    proc = subprocess.run(args, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, proc.stderr
    report = json.loads(proc.stdout.strip().splitlines()[-1])
    assert report["stop_reason"] == "max duration"  # the node ran to its end, unlogged
    assert report["tx"] > 0 and report["log_unwritten"] == report["tx"]
    last = proc.stderr.strip().splitlines()[-1]
    assert last == (
        f"wall-dummy-node: error: --log {log_path}: OSError: [Errno 28] No space left on "
        f"device; the run went on, {report['tx']} records not written"
    )
