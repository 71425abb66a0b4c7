"""What the tests of every CLI check of it: run in-process, a usage error and an input where
the output goes; in a process of its own, a stop signal once its work is under way."""

from __future__ import annotations

import os
import signal
import subprocess
from collections.abc import Callable, Sequence
from pathlib import Path

import pytest


def usage_error_lines(
    capsys: pytest.CaptureFixture[str], main: Callable[[list[str]], object], argv: Sequence[str]
) -> list[str]:
    """Run ``main(argv)`` expecting argparse's usage error: exit code 2 and nothing on stdout.

    Returns
    -------
    list[str]
        The stderr lines: the usage first, ``PROG: error: ...`` last.
    """
    with pytest.raises(SystemExit) as exc:
        main(list(argv))
    assert exc.value.code == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    return captured.err.strip().splitlines()


def assert_input_in_out_refused(
    capsys: pytest.CaptureFixture[str],
    main: Callable[[list[str]], object],
    argv: Sequence[str],
    *,
    prog: str,
    flag: str,
    out: Path,
    content: str,
) -> None:
    """Run ``main`` with ``flag``'s input file (``content``) where ``--out`` writes its
    results.json, expecting the refusal before anything runs: exit code 1, nothing on stdout,
    the one error line naming both, the input untouched and nothing else written into ``out``.
    """
    out.mkdir()
    path = out / "results.json"
    path.write_text(content, encoding="utf-8")
    assert main([*argv, flag, str(path), "--out", str(out)]) == 1
    captured = capsys.readouterr()
    assert captured.out == ""  # nothing ran: no table, no progress
    assert captured.err == (
        f"{prog}: error: --out {path}: the same file as {flag} {path}, which it would overwrite\n"
    )
    assert path.read_text(encoding="utf-8") == content
    assert sorted(p.name for p in out.iterdir()) == ["results.json"]


def signalled_after_first_line(
    argv: Sequence[str], signum: int, *, first_line_has: str, timeout_s: float
) -> tuple[int, str]:
    """Run ``argv`` (interpreted), send it ``signum`` once it has written its first stderr line
    (which must contain ``first_line_has``: the work is under way), and wait for its end.

    Returns
    -------
    tuple[int, str]
        Its exit code and the rest of its stderr.
    """
    proc = subprocess.Popen(
        list(argv),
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
    assert first_line_has in first, first
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=timeout_s)
    finally:
        proc.kill()
    return proc.returncode, err
