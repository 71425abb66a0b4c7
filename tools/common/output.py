"""The output directory of a command (``--out``): judged before, created when the run starts;
and the one way a results file is written (:func:`write_text_atomic`)."""

from __future__ import annotations

import contextlib
import os
import secrets
from pathlib import Path

from vbus.errors import VbusError
from vbus.log import check_output_dir, check_output_file

OUTPUT_FILES = ("results.json", "report.md")
"""The files every mode writes directly in ``--out``."""


def make_output_dir(out: str | os.PathLike[str], *subdirs: str) -> Path:
    """Create ``--out`` and its ``subdirs``, once the run is about to start, or fail in one line.

    Judges the path first with :func:`vbus.log.check_output_dir`, which creates nothing. Some
    paths only fail when made (``/proc/x`` passes the permission check as root; a full disk), so
    the creation is reported in the same ``--out PATH: ...`` form. The files written directly in
    it (:data:`OUTPUT_FILES`) are then checked with :func:`vbus.log.check_output_file`.

    Raises
    ------
    VbusError
        ``"--out /proc/x: cannot create it (No such file or directory)"`` and the like.
    """
    check_output_dir(out, "--out")
    base = Path(out)
    for target in (base, *(base / sub for sub in subdirs)):
        try:
            target.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            what = "it" if target == base else str(target)
            raise VbusError(
                f"--out {os.fspath(out)}: cannot create {what} ({exc.strerror or exc})"
            ) from exc
    for name in OUTPUT_FILES:
        check_output_file(base / name, "--out")
    return base


def write_text_atomic(path: str | os.PathLike[str], text: str, *, durable: bool = True) -> None:
    """Replace ``path`` with ``text`` (UTF-8) atomically: a reader, or a process killed at any
    moment (SIGKILL, a full disk, a file size limit), sees the old file or the new one whole,
    never a part. A results file a crash truncated would lose the previous good one.

    The text goes to a temporary file in the same directory, then ``os.replace``-s the target.
    Its name nobody can guess (process id and random bits: two writers of one path never share
    it), it is created new (``O_EXCL``) and never through a symlink (``O_NOFOLLOW``), so in a
    shared directory another user cannot plant a file or a link to be written through; and a
    symlink at ``path`` itself is replaced, its target never written. The mode is any file's
    the user writes (umask), not private as ``mkstemp``'s.

    Parameters
    ----------
    path
        The file to replace (or create).
    text
        Its whole new content.
    durable
        ``fsync`` the file before the rename (default), so that a power cut too leaves the old
        or the new file; False where the write runs between two events of a wall-clock run,
        in which a disk flush could stall the loop for tens of ms (the rename stays atomic for
        every crash of the process).

    Raises
    ------
    OSError
        The write failed; ``path`` is as it was and the temporary file is removed.
    """
    target = Path(path)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(tmp, flags, 0o666)  # raises before anything of ours exists to clean up
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as out:
            out.write(text)
            if durable:
                out.flush()
                os.fsync(out.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise
