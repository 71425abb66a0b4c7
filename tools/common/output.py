"""The output directory of a command (``--out``): judged before, created when the run starts;
and the one way a results file is written (:func:`write_text_atomic`)."""

from __future__ import annotations

import contextlib
import errno
import os
import re
import secrets
import stat
import time
from collections.abc import Iterator, Sequence
from pathlib import Path

from vbus.errors import VbusError
from vbus.log import check_output_dir, check_output_file, check_replaced_file, lock_or_refuse

OUTPUT_FILES = ("results.json", "report.md")
"""The files every mode writes directly in ``--out``."""

STALE_TEMP_S = 3600.0
"""Age (modification time) from which a temporary file of :func:`write_text_atomic` is a dead
writer's leftover, removed by the next save of the same file: a save takes milliseconds (a
6 MB results file, tens), so only a writer killed mid-save leaves one this old (or a clock
stepped by an hour: that writer's rename then fails, an error, never a torn file)."""

# The absolute paths whose directory this process has swept of stale temporaries (once each).
_swept: set[str] = set()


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
        check_output_file(base / name, "--out", replaced=True)
    return base


@contextlib.contextmanager
def claimed_output_dir(out: str | os.PathLike[str]) -> Iterator[None]:
    """Hold the existing directory ``out`` for this run alone while inside: an exclusive
    ``flock`` on the directory itself (no lock file left in it), released on leaving, or by
    the kernel when the process dies (SIGKILL too). Two runs given one ``--out`` would replace
    each other's ``results.json`` at every save and mix their logs, the last save winning
    without a word: the second is refused before its first run.

    Raises
    ------
    VbusError
        ``"--out DIR: another run is writing into it; wait for it to end or choose another
        --out"``.
    """
    fd = os.open(out, os.O_RDONLY | getattr(os, "O_DIRECTORY", 0) | getattr(os, "O_CLOEXEC", 0))
    try:
        lock_or_refuse(
            fd,
            f"--out {os.fspath(out)}: another run is writing into it; wait for it to end or "
            "choose another --out",
        )
        yield
    finally:
        os.close(fd)


def results_lock_path(path: str | os.PathLike[str]) -> Path:
    """The lock file of a results file ``path`` that :func:`claimed_output_file` holds:
    ``.<name>.lock`` beside it (``.results.json.lock``)."""
    target = Path(path)
    return target.with_name(f".{target.name}.lock")


@contextlib.contextmanager
def claimed_output_file(path: str | os.PathLike[str] | None, option: str) -> Iterator[None]:
    """Hold the results file ``path`` for this run alone while inside: an exclusive ``flock``
    on its lock file (:func:`results_lock_path`, created empty if missing and left there),
    released on leaving or by the kernel when the process dies (SIGKILL too). The file itself
    cannot carry the lock: each :func:`write_text_atomic` replaces it with a new one. Two runs
    given one ``option`` file would replace each other's results at every save, the last
    winning without a word: the second is refused before it runs. Nothing is held (no lock
    file made) for ``path`` None, in a directory that does not exist, or at a device, FIFO or
    socket (:func:`vbus.log.check_replaced_file`): the option's own check reports those.

    Raises
    ------
    VbusError
        ``"OPTION FILE: another run is writing these results; wait for it to end or write
        them elsewhere"``.
    """
    if path is None or not Path(path).parent.is_dir() or check_replaced_file(path) is not None:
        yield
        return
    lock = results_lock_path(path)
    flags = os.O_RDONLY | os.O_CREAT | getattr(os, "O_NOFOLLOW", 0) | getattr(os, "O_CLOEXEC", 0)
    try:
        fd = os.open(lock, flags, 0o600)
    except OSError as exc:
        raise VbusError(
            f"{option} {os.fspath(path)}: cannot open its lock file {lock} ({exc.strerror or exc})"
        ) from exc
    try:
        lock_or_refuse(
            fd,
            f"{option} {os.fspath(path)}: another run is writing these results; wait for it "
            "to end or write them elsewhere",
        )
        yield
    finally:
        os.close(fd)


def write_text_atomic(
    path: str | os.PathLike[str], text: str | Sequence[str], *, durable: bool = True
) -> None:
    """Replace ``path`` with ``text`` (UTF-8) atomically: a reader, or a process killed at any
    moment (SIGKILL, a full disk, a file size limit), sees the old file or the new one whole,
    never a part. A results file a crash truncated would lose the previous good one.

    The text goes to a temporary file in the same directory, then ``os.replace``-s the target.
    Its name, ``.<name>.<pid>.<8 hex digits>.tmp`` (``.results.json.4242.9f3ac1d2.tmp``),
    nobody can guess (process id and 32 random bits: two writers of one path, on one host or
    several, never share it), it is created new (``O_EXCL``) and never through a symlink
    (``O_NOFOLLOW``), so in a shared directory another user cannot plant a file or a link to be
    written through; and a symlink at ``path`` itself is replaced, its target never written
    (a device, FIFO or socket, or a link to one, is refused: the rename would remove it).
    A writer killed between the creation and the rename (SIGKILL, the OOM killer, a power cut)
    leaves its temporary file; the first save of the same path by a later process, before it
    writes (so also a save that then fails, as on the full disk a leftover fills), removes
    those of this pattern that are ours (owner), regular files and older than
    :data:`STALE_TEMP_S` (:func:`_remove_stale_temps`), and leaves every other file alone.

    An existing regular file at ``path`` is treated as ``open(path, "w")`` would treat it,
    although the rename only needs a writable directory: one we may not write
    (``os.access``), or with no write bit for anyone (``chmod 444``: refused even for root,
    for whom ``os.access`` is always true), is refused with ``PermissionError`` (EACCES) and
    left as it is; otherwise the new file gets its permission bits (set-user/group-ID dropped
    if another user owned it: the new file is ours). A new file gets the umask's mode, as any
    file the user writes, not a private one as ``mkstemp``'s.

    Parameters
    ----------
    path
        The file to replace (or create).
    text
        Its whole new content, or that content in pieces, written one after the other (a
        large file without one large string made of it).
    durable
        ``fsync`` the file before the rename (default), so that a power cut too leaves the old
        or the new file; False where the write runs between two events of a wall-clock run,
        in which a disk flush could stall the loop for tens of ms (the rename stays atomic for
        every crash of the process).

    Raises
    ------
    PermissionError
        ``path`` is a file we may not write, or a read-only one; nothing was written.
    OSError
        EINVAL: ``path`` is a device, FIFO or socket, or a link to one (``/dev/null``,
        ``/dev/stdout``), which the rename would remove; nothing was written.
    OSError
        The write failed; ``path`` is as it was and the temporary file is removed.
    """
    target = Path(path)
    mode = _replaced_mode(target)
    # Before the write, not after it: on a full disk, to which a leftover may add, the write
    # fails, and a sweep that waited for a success would never run.
    _remove_stale_temps(target)
    tmp = target.with_name(f".{target.name}.{os.getpid()}.{secrets.token_hex(4)}.tmp")
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    fd = os.open(tmp, flags, 0o666)  # raises before anything of ours exists to clean up
    try:
        try:
            if mode is not None:
                os.fchmod(fd, mode)
            out = os.fdopen(fd, "w", encoding="utf-8")
        except BaseException:
            os.close(fd)  # no file object owns it yet
            raise
        with out:
            if isinstance(text, str):
                out.write(text)
            else:
                out.writelines(text)
            if durable:
                out.flush()
                os.fsync(out.fileno())
        os.replace(tmp, target)
    except BaseException:
        with contextlib.suppress(OSError):
            os.unlink(tmp)
        raise


def _remove_stale_temps(target: Path) -> None:
    """Remove the temporary files a killed :func:`write_text_atomic` of ``target`` left beside
    it: its name pattern exactly, our own, regular files (not links), older than
    :data:`STALE_TEMP_S`. Once per path and process (one directory listing, in a save that
    may run between two events of a wall-clock run); any error leaves them be."""
    key = os.path.abspath(target)
    if key in _swept:
        return
    _swept.add(key)
    pattern = re.compile(rf"\.{re.escape(target.name)}\.[0-9]+\.[0-9a-f]{{8}}\.tmp")
    cutoff_s = time.time() - STALE_TEMP_S
    with contextlib.suppress(OSError), os.scandir(target.parent) as entries:
        for entry in entries:
            if not pattern.fullmatch(entry.name):
                continue
            with contextlib.suppress(OSError):
                status = entry.stat(follow_symlinks=False)
                if (
                    stat.S_ISREG(status.st_mode)
                    and status.st_uid == os.geteuid()
                    and status.st_mtime < cutoff_s
                ):
                    os.unlink(entry.path)


def _replaced_mode(target: Path) -> int | None:
    """The permission bits for the file replacing ``target`` (None: none there, or not a
    regular file: the umask's), or PermissionError if ``target`` may not be written, or
    OSError (EINVAL) if it is a device, FIFO or socket, or a link to one, which the rename
    would remove (:func:`vbus.log.check_replaced_file`) (:func:`write_text_atomic`)."""
    refusal = check_replaced_file(target)
    if refusal is not None:  # a device, FIFO or socket would be removed, not written
        raise OSError(errno.EINVAL, refusal, os.fspath(target))
    try:
        status = os.lstat(target)
    except OSError:
        return None  # nothing there (or a directory in the way: os.open will say)
    if not stat.S_ISREG(status.st_mode):
        return None
    if status.st_mode & 0o222 == 0 or not os.access(target, os.W_OK):
        raise PermissionError(errno.EACCES, os.strerror(errno.EACCES), os.fspath(target))
    mode = status.st_mode & 0o7777
    if status.st_uid != os.geteuid():
        mode &= ~(stat.S_ISUID | stat.S_ISGID)
    return mode
