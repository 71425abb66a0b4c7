"""Progress of a long command on stderr: a bar on a terminal, a line per tenth elsewhere."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """Progress of ``total`` items on a stream (stderr by default).

    On a terminal a bar redrawn in place (carriage returns); otherwise, so that a log file or a
    pipe gets no flood of ``\r``, one plain line each time another tenth is done (and at the
    end), nothing for 0 done.

    Parameters
    ----------
    label
        What the items are ("runs", "cases").
    prefix
        Start of each line (the program's name).
    stream
        Where to write; ``None``: ``sys.stderr`` at each call.
    tty
        Force terminal (True) or plain-line (False) output; ``None``: ``stream.isatty()``.
    """

    WIDTH = 30

    def __init__(
        self,
        label: str,
        prefix: str = "",
        stream: TextIO | None = None,
        tty: bool | None = None,
    ) -> None:
        self._label = label
        self._prefix = prefix
        self._stream = stream
        self._tty = tty
        self._started = time.monotonic()
        self._last_tenth = 0

    def __call__(self, done: int, total: int) -> None:
        """Report ``done`` of ``total``."""
        stream = self._stream if self._stream is not None else sys.stderr
        tty = self._tty if self._tty is not None else stream.isatty()
        elapsed = time.monotonic() - self._started
        text = f"{done}/{total} {self._label}, {elapsed:5.1f} s"
        if tty:
            filled = self.WIDTH * done // max(total, 1)
            bar = "#" * filled + "-" * (self.WIDTH - filled)
            stream.write(f"\r{self._prefix}[{bar}] {text}" + ("\n" if done >= total else ""))
            stream.flush()
            return
        tenth = 10 * done // max(total, 1)  # 10 exactly when all are done
        if tenth > self._last_tenth:
            self._last_tenth = tenth
            stream.write(f"{self._prefix}{text}\n")
            stream.flush()
