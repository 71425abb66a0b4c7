"""Run a child process so that a stop signal ends it and everything it started.

``subprocess.run`` kills its child when an exception (a stop signal raised by
:func:`vbus.cli_common.stop_signals_raise`, Ctrl-C's ``KeyboardInterrupt``) unwinds its wait,
but only that child: the processes it started itself (a VM behind a script, the nodes a
benchmark measures, a study's workers) run on, orphaned. :func:`run_child` starts the child in
a process group of its own and, on such an exception, ends the group: SIGTERM first, which a
child that cleans up on it uses (the vcan VM's script kills its VM, brake-study its workers),
then SIGKILL for what is left after a grace time.
"""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
from collections.abc import Sequence
from typing import Any

#: How long the group has after SIGTERM before SIGKILL [s].
GRACE_S = 5.0


def run_child(
    cmd: Sequence[str], *, check: bool = False, grace_s: float = GRACE_S, **popen: Any
) -> subprocess.CompletedProcess[bytes]:
    """``subprocess.run(cmd, check=check, **popen)`` (no output captured: pass ``stdout``,
    ``stderr`` as for ``Popen``), the child the leader of a new process group, which an
    exception while waiting ends (module docstring) before it propagates.

    Raises
    ------
    subprocess.CalledProcessError
        ``check`` and a non-zero exit.
    """
    proc = subprocess.Popen(list(cmd), start_new_session=True, **popen)
    try:
        returncode = proc.wait()
    except BaseException:
        end_group(proc, grace_s)
        raise
    if check and returncode:
        raise subprocess.CalledProcessError(returncode, list(cmd))
    return subprocess.CompletedProcess(list(cmd), returncode)


def end_group(proc: subprocess.Popen[bytes], grace_s: float = GRACE_S) -> None:
    """End ``proc``'s process group (``proc`` its leader): SIGTERM, then after ``grace_s``
    SIGKILL to whatever of it is left, the leader reaped."""
    _signal_group(proc.pid, signal.SIGTERM)
    with contextlib.suppress(subprocess.TimeoutExpired):
        proc.wait(timeout=grace_s)
    _signal_group(proc.pid, signal.SIGKILL)  # members that outlived the leader, too
    proc.wait()


def _signal_group(pgid: int, signum: int) -> None:
    with contextlib.suppress(ProcessLookupError, PermissionError):  # the group has ended
        os.killpg(pgid, signum)
