"""stop_signals_raise: a stop signal unwinds the body, so a subprocess it waits for is killed.

Without it, a SIGTERM's default action ended ``brake-bench`` at once and left the
``brake-study`` it was timing running, orphaned, for minutes.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from vbus.cli_common import STOP_SIGNALS, StopSignalError, stop_signals_raise


@pytest.mark.parametrize("signum", STOP_SIGNALS, ids=lambda s: signal.Signals(s).name)
def test_a_stop_signal_raises_in_the_body_and_the_handlers_are_given_back(signum: int) -> None:
    before = {s: signal.getsignal(s) for s in STOP_SIGNALS}
    expected = f"^stopped by {signal.Signals(signum).name}$"
    with pytest.raises(StopSignalError, match=expected), stop_signals_raise():
        os.kill(os.getpid(), signum)  # (its handler runs before the next bytecode)
    assert {s: signal.getsignal(s) for s in STOP_SIGNALS} == before


def test_the_subprocess_waited_for_is_ended_with_the_body(tmp_path: Path) -> None:
    pid_file = tmp_path / "pid"
    code = f"import os, time; open({str(pid_file)!r}, 'w').write(str(os.getpid())); time.sleep(600)"
    started = threading.Event()

    def signal_once_started() -> None:
        while not pid_file.exists() or not pid_file.read_text():
            started.wait(0.01)
        os.kill(os.getpid(), signal.SIGTERM)

    sender = threading.Thread(target=signal_once_started)
    with pytest.raises(StopSignalError, match=r"^stopped by SIGTERM$"), stop_signals_raise():
        sender.start()
        subprocess.run([sys.executable, "-c", code], check=False, timeout=120)
    sender.join()
    child = int(pid_file.read_text())
    with pytest.raises(ProcessLookupError):  # killed and reaped by subprocess.run
        os.kill(child, 0)
