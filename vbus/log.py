"""Writing a simulated run as a CAN log file, with the simulated timestamps.

python-can's writers are chosen by suffix (``.log`` candump ``-L`` format, ``.asc``, ``.blf``,
...), so the file reads back with `can.LogReader`, ``cantools decode`` and ``canplayer``. A
``.log`` file is a pure function of the frames: the same run gives the same bytes. (ASC and BLF
headers carry the wall-clock date of writing, so only their frame records are reproducible.)
"""

import contextlib
import errno
import fcntl
import io
import locale
import logging
import os
import stat
import struct
from collections.abc import Callable, Iterable
from heapq import heappop, heappush
from pathlib import Path
from typing import IO, Any

import can
from can.io.blf import BLFParseError
from can.io.generic import BinaryIOMessageReader, MessageWriter, TextIOMessageWriter
from can.io.logger import MESSAGE_WRITERS
from can.io.player import MESSAGE_READERS

from dbc import Frame

from .convert import from_message, to_message
from .errors import VbusError, one_line
from .input_file import open_regular_file
from .result import LoggedFrame, SimResult

__all__ = [
    "DEFAULT_CHANNEL",
    "LOG_SUFFIXES",
    "check_log_path",
    "check_output_dir",
    "check_output_file",
    "check_planted_log",
    "check_replaced_file",
    "create_log_file",
    "open_log_writer",
    "read_log",
    "read_messages",
    "write_log",
]

log = logging.getLogger(__name__)

DEFAULT_CHANNEL = "vcan0"
"""Channel written into logs: what ``canplayer`` replays onto unless told otherwise."""

LOG_SUFFIXES: dict[str, str] = {".log": "candump -L", ".asc": "Vector ASC", ".blf": "Vector BLF"}
"""The log formats the commands' ``--log`` accepts (suffix -> format); python-can writes more
(``.txt``, ``.csv``, ...), but those are not CAN logs ``cantools``/``canplayer`` read back."""


def _writable_dir(directory: Path, shown: str) -> None:
    if not directory.exists():
        raise VbusError(f"{shown}: directory does not exist")
    if not directory.is_dir():
        raise VbusError(f"{shown}: {directory} is not a directory")
    if not os.access(directory, os.W_OK | os.X_OK):
        raise VbusError(f"{shown}: directory is not writable")


def check_output_file(path: str | os.PathLike[str], option: str, *, replaced: bool = False) -> None:
    """Check, before any work, that the file ``path`` given with ``option`` can be created.

    ``replaced``: the file is written by replacing whatever is at ``path`` (a results file,
    ``tools.common.output.write_text_atomic``), so a device, FIFO or socket there (or a link
    to one: ``/dev/stdout``) is refused too (:func:`check_replaced_file`). A log is opened and
    written through, so a FIFO of it gets the frames.

    Raises
    ------
    VbusError
        ``"<option> <path>: directory does not exist"`` (or is not a directory, not writable),
        or the path is an existing directory, or (``replaced``) not a regular file.
    """
    target = Path(path)
    shown = f"{option} {os.fspath(path)}"
    if target.is_dir():
        raise VbusError(f"{shown}: is a directory")
    _writable_dir(target.parent, shown)
    if replaced:
        refusal = check_replaced_file(path)
        if refusal is not None:
            raise VbusError(f"{shown}: {refusal}")


_SPECIAL_FILES = (
    (stat.S_ISCHR, "a character device"),
    (stat.S_ISBLK, "a block device"),
    (stat.S_ISFIFO, "a FIFO"),
    (stat.S_ISSOCK, "a socket"),
)


def check_replaced_file(path: str | os.PathLike[str]) -> str | None:
    """Why a file written by replacing ``path`` (a rename onto it) must not be written there,
    None if it may: nothing there, a regular file, a directory (which the rename refuses), or
    a link to one of those or to nothing (the link is replaced, its target never written).

    A device, FIFO or socket at ``path``, or a link to one, would be removed and replaced by a
    regular file, not written into: ``--results /dev/null`` run as root would delete
    ``/dev/null`` for the whole host, ``--results /dev/stdout`` its link; a FIFO's reader
    would get nothing.
    """
    try:
        status = os.lstat(path)
        if stat.S_ISLNK(status.st_mode):
            status = os.stat(path)
    except OSError:
        return None  # nothing there, or a link to nothing: the rename creates the file
    for is_kind, kind in _SPECIAL_FILES:
        if is_kind(status.st_mode):
            return (
                f"not a regular file ({kind}), which writing the results would replace, not "
                "write into; give the path of a regular file"
            )
    return None


def check_output_dir(path: str | os.PathLike[str], option: str) -> None:
    """Check that the output directory ``path`` exists writable or can be created (nearest
    existing ancestor writable), without creating it.

    Raises
    ------
    VbusError
        ``"<option> <path>: ..."`` naming what is in the way.
    """
    target = Path(path)
    shown = f"{option} {os.fspath(path)}"
    if target.exists():
        _writable_dir(target, shown)
        return
    ancestor = target.parent
    while not ancestor.exists() and ancestor != ancestor.parent:
        ancestor = ancestor.parent
    if not ancestor.is_dir():
        raise VbusError(f"{shown}: {ancestor} is not a directory")
    if not os.access(ancestor, os.W_OK | os.X_OK):
        raise VbusError(f"{shown}: cannot create it ({ancestor} is not writable)")


def _shared_directory(directory: Path) -> os.stat_result | None:
    """The status of ``directory`` if anyone may create names in it but only remove their own
    (sticky and world-writable: ``/tmp``, ``/var/tmp``, ``/dev/shm``), else None."""
    try:
        status = os.stat(directory)
    except OSError:
        return None
    shared = stat.S_ISVTX | stat.S_IWOTH
    return status if stat.S_ISDIR(status.st_mode) and status.st_mode & shared == shared else None


MAX_LINKS = 40
"""Symbolic links followed resolving a log's directory before giving up (Linux's limit)."""


def _log_directory(path: str | os.PathLike[str], option: str) -> Path:
    """The directory a log at ``path`` goes into, every symbolic link on the way resolved,
    each checked as the kernel's ``fs.protected_symlinks`` does: a link in a sticky
    world-writable directory (:func:`_shared_directory`) owned neither by us nor by that
    directory's owner is refused, wherever it is on the way (``/tmp/logs`` in
    ``/tmp/logs/brake.log``, or inside a link's target). A name that does not exist yet ends
    the walk (nothing there to follow).

    Raises
    ------
    VbusError
        ``"--log /tmp/logs/x.log: /tmp/logs is a symbolic link of another user (uid 1000) in
        the shared directory /tmp: not followed (it may lead to any directory); remove it or
        log elsewhere"``, or more than :data:`MAX_LINKS` links on the way.
    """
    shown = f"{option} {os.fspath(path)}"
    parent = os.path.dirname(os.path.join(os.getcwd(), os.fspath(path)))
    pending = parent.split(os.sep)
    current = os.sep  # a real path: no link in it
    links = 0
    while pending:
        name = pending.pop(0)
        if name in ("", "."):
            continue
        if name == "..":
            current = os.path.dirname(current)
            continue
        candidate = os.path.join(current, name)
        try:
            status = os.lstat(candidate)
        except OSError:
            return Path(os.path.join(candidate, *pending))  # nothing there (yet) to follow
        if not stat.S_ISLNK(status.st_mode):
            current = candidate
            continue
        directory = _shared_directory(Path(current))
        if directory is not None and status.st_uid not in {os.geteuid(), directory.st_uid}:
            raise VbusError(
                f"{shown}: {candidate} is a symbolic link of another user (uid {status.st_uid})"
                f" in the shared directory {current}: not followed (it may lead to any "
                "directory); remove it or log elsewhere"
            )
        links += 1
        if links > MAX_LINKS:
            raise VbusError(f"{shown}: more than {MAX_LINKS} symbolic links on the way")
        try:
            target = os.readlink(candidate)
        except OSError:  # gone since: nothing there to follow
            return Path(os.path.join(candidate, *pending))
        if os.path.isabs(target):
            current = os.sep
        pending = target.split(os.sep) + pending
    return Path(current)


def _refuse_planted(
    path: str | os.PathLike[str],
    option: str,
    status: os.stat_result,
    directory: os.stat_result,
    parent: Path,
) -> None:
    """Refuse what ``os.lstat`` found at ``path`` in the shared directory ``parent`` (status
    ``directory``) if another user may have put it there: a link or file owned neither by us
    nor by the directory's owner, or a file of any owner with more than one hard link (another
    user's hard link to a file of ours has our owner)."""
    shown = f"{option} {os.fspath(path)}"
    if status.st_uid in {os.geteuid(), directory.st_uid}:
        if stat.S_ISREG(status.st_mode) and status.st_nlink > 1:
            raise VbusError(
                f"{shown}: a file with {status.st_nlink} hard links in the shared directory "
                f"{parent}: not written (another user may have linked a file of ours there); "
                "remove it or log elsewhere"
            )
        return
    where = f"of another user (uid {status.st_uid}) in the shared directory {parent}"
    if stat.S_ISLNK(status.st_mode):
        raise VbusError(
            f"{shown}: a symbolic link {where}: not followed (it may point at any file we may "
            "write); remove it or log elsewhere"
        )
    raise VbusError(f"{shown}: a file {where}: not written; remove it or log elsewhere")


def check_planted_log(
    path: str | os.PathLike[str], option: str = "--log", *, _links: int = 0
) -> None:
    """Refuse a log path that another user may have planted: in a sticky world-writable
    directory (:func:`_shared_directory`), a symbolic link or an existing file (or FIFO) at
    ``path`` owned neither by us nor by the directory's owner; and the same for every link on
    the way to ``path``'s directory (:func:`_log_directory`); and an existing file there with
    more than one hard link, whoever owns it (another user's hard link to a file of ours is
    ours: ``fs.protected_hardlinks`` would not have let them make it). Creates nothing.

    That is the kernel's ``fs.protected_symlinks`` and ``fs.protected_regular`` rule, kept
    here whatever the host's settings (both are off on many hosts and containers, and do not
    exist on others): ``--log /tmp/brake.log`` must not write through another user's link to
    a file of their choosing (with our, possibly root's, rights), nor into their file or FIFO.
    A link of our own, or of the directory's owner, is followed as always (and the rule
    applies again where it leads, as the kernel's does); elsewhere (a
    directory of our own) nothing changes. A world-writable directory without the sticky bit
    protects nothing (anyone may replace any name in it): log elsewhere.

    Raises
    ------
    VbusError
        ``"--log /tmp/x.log: a symbolic link of another user (uid 1000) in the shared
        directory /tmp: not followed (it may point at any file we may write); remove it or
        log elsewhere"``, the same for a file of another user, a file with hard links, or a
        link on the way (:func:`_log_directory`).
    """
    target = Path(path)
    parent = _log_directory(path, option)
    directory = _shared_directory(parent)
    if directory is None:
        return
    try:
        status = os.lstat(target)
    except OSError:
        return  # nothing there yet (or unreadable: the open will say)
    _refuse_planted(path, option, status, directory, parent)
    if stat.S_ISLNK(status.st_mode):  # ours (or the owner's): where it leads, the rule again
        check_planted_log(_link_target(path, option, parent, _links), option, _links=_links + 1)


CREATE_TRIES = 8
"""How often :func:`create_log_file` tries to create a log anew when it finds nothing at a
name whose creation had just failed (another user removing and re-planting a link there)."""


def _link_target(path: str | os.PathLike[str], option: str, parent: Path, links: int) -> str:
    """Where the link at ``path`` (in the real directory ``parent``) leads, after ``links``
    links already followed on the way to it."""
    if links >= MAX_LINKS:
        raise VbusError(
            f"{option} {os.fspath(path)}: more than {MAX_LINKS} symbolic links on the way"
        )
    try:
        return os.path.join(parent, os.readlink(path))
    except OSError as exc:
        raise VbusError(
            f"{option} {os.fspath(path)}: cannot read the link ({exc.strerror})"
        ) from exc


def create_log_file(
    path: str | os.PathLike[str], option: str = "--log", *, _links: int = 0
) -> tuple[int, int] | None:
    """Make ``path`` safe for a writer that opens it by name (python-can's writers do).

    In a sticky world-writable directory the log is either created here, new and never through
    a link (``O_CREAT | O_EXCL | O_NOFOLLOW``), or found there as a file or link of our own (or
    of the directory's owner) and used as it is; a link or file of another user is refused
    (:func:`check_planted_log`). When the creation fails because something is at the name but
    nothing is there when it is looked at (another user removing and re-planting a link), the
    creation is tried again, :data:`CREATE_TRIES` times in all: this never returns with the
    name unchecked. A name we own there can be removed or replaced by no other user (the
    sticky bit) but the directory's owner, so the writer's open that follows finds our file,
    or our own link (where it leads, the same is done again); :func:`open_log_writer` also
    checks, once the writer has opened it, that it is the file found here. Elsewhere nothing
    is done.

    Returns
    -------
    tuple of int or None
        ``(st_dev, st_ino)`` of the file created or found (through our own link: its target),
        in a shared directory; None elsewhere, or for a link of ours to nothing yet.

    Raises
    ------
    VbusError
        A link or file another user planted (:func:`check_planted_log`), also one planted
        between the check and the creation; or a name emptied and re-filled at every try.
    """
    parent = _log_directory(path, option)
    directory = _shared_directory(parent)
    if directory is None:
        return None
    flags = os.O_WRONLY | os.O_CREAT | os.O_EXCL | getattr(os, "O_NOFOLLOW", 0)
    for _ in range(CREATE_TRIES):
        try:
            fd = os.open(path, flags, 0o666)
        except FileExistsError:
            pass
        except OSError as exc:
            if exc.errno != errno.ELOOP:
                raise VbusError(
                    f"{option} {os.fspath(path)}: cannot create it ({exc.strerror})"
                ) from exc
        else:
            try:
                created = os.fstat(fd)
            finally:
                os.close(fd)
            return created.st_dev, created.st_ino
        try:
            status = os.lstat(path)  # there now: whose is it?
        except FileNotFoundError:
            continue  # gone again: create it ourselves, never open it by name unchecked
        _refuse_planted(path, option, status, directory, parent)
        if not stat.S_ISLNK(status.st_mode):
            return status.st_dev, status.st_ino
        # Our own link (or the directory owner's): followed, the rule applied where it leads.
        linked = _link_target(path, option, parent, _links)
        found = create_log_file(linked, option, _links=_links + 1)
        if found is not None:
            return found
        try:
            followed = os.stat(path)
        except FileNotFoundError:
            return None  # to nothing yet: the writer creates its target, as without the check
        return followed.st_dev, followed.st_ino
    raise VbusError(
        f"{option} {os.fspath(path)}: something at that name in the shared directory "
        f"{parent} vanished each time, {CREATE_TRIES} times (another user racing us?); "
        "log elsewhere"
    )


_FILE_WRITERS: dict[type[MessageWriter], str] = {
    can.CanutilsLogWriter: "w",
    can.ASCWriter: "w",
    can.BLFWriter: "wb",
    can.CSVWriter: "w",
    can.TRCWriter: "w",
    can.Printer: "w",
}
"""python-can's writers that take an open file object instead of a name, with the mode they
would open a name in (text modes in the locale's encoding, as they do)."""


def _open_checked(
    path: str | os.PathLike[str], option: str, expected: tuple[int, int] | None, mode: str
) -> IO[Any]:
    """``path`` opened for writing (created if ``expected`` is None), checked to be the file
    ``expected`` (st_dev, st_ino) if given, and locked (:func:`_lock_log`), before it is
    truncated."""
    refused = VbusError(
        f"{option} {os.fspath(path)}: the file opened is not the one created there "
        "(replaced in between); log elsewhere"
    )
    create = os.O_CREAT if expected is None else 0
    try:
        fd = os.open(path, os.O_WRONLY | create | getattr(os, "O_CLOEXEC", 0), 0o666)
    except FileNotFoundError:
        if expected is None:
            raise
        raise refused from None
    try:
        opened = os.fstat(fd)
        if expected is not None and (opened.st_dev, opened.st_ino) != expected:
            raise refused
        if stat.S_ISREG(opened.st_mode):  # (a FIFO of ours is written as it is)
            _lock_log(fd, path, option)
            os.ftruncate(fd, 0)
        # open() on the checked descriptor (the opener ignores the name and flags) rather than
        # os.fdopen: the file's ``name`` is the path, which some writers read (TRC's header).
        encoding = None if "b" in mode else locale.getpreferredencoding(False)
        return open(path, mode, encoding=encoding, opener=lambda _name, _flags: fd)
    except BaseException:
        os.close(fd)
        raise


def lock_or_refuse(fd: int, refusal: str) -> None:
    """Take the file (or directory) open on ``fd`` for this process alone: an exclusive
    ``flock``, held until the descriptor is closed, also by a SIGKILL.

    Raises
    ------
    VbusError
        ``refusal``, if another process holds it.
    """
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        raise VbusError(refusal) from None


def _lock_log(fd: int, path: str | os.PathLike[str], option: str) -> None:
    """Take the log file open on ``fd`` for this process alone (:func:`lock_or_refuse`), or
    refuse it: two runs given one ``--log`` would each truncate it and write over the other's
    frames at their own offsets, leaving a file neither reads back (NUL bytes where one's
    frames were)."""
    lock_or_refuse(
        fd,
        f"{option} {os.fspath(path)}: another process is writing this log (two runs logging "
        "into one file would destroy each other's frames); log elsewhere",
    )


def open_log_writer(path: str | os.PathLike[str], option: str = "--log") -> MessageWriter:
    """``can.Logger(path)``, the file made safe first (:func:`create_log_file`): in a shared
    directory the file created or found there is opened here, checked to be that file (same
    ``st_dev``, ``st_ino``) before anything is truncated or written, and handed to the writer
    open (the writers of :data:`_FILE_WRITERS`: ``.log``, ``.asc``, ``.blf``, ``.csv``,
    ``.trc``, ``.txt``); another writer (``.gz``, ``.db``, ``.mf4``) opens it by name, and the
    file it opened is checked the same way after. A file replaced in between (only the
    directory's owner or root can replace our name in a sticky directory) is refused.
    Elsewhere too a writer of :data:`_FILE_WRITERS` is handed the file opened here, and a
    regular file is locked for this process before it is truncated (:func:`_lock_log`): a
    log another run is writing is refused, never truncated.

    Raises
    ------
    VbusError
        As :func:`create_log_file`, ``"--log /tmp/x.log: the file opened is not the one
        created there (replaced in between); log elsewhere"``, or ``"--log x.log: another
        process is writing this log (...); log elsewhere"``.
    ValueError, OSError
        From python-can (an unknown suffix, a file that cannot be opened).
    """
    expected = create_log_file(path, option)
    writer_class = MESSAGE_WRITERS.get(Path(path).suffix.lower())
    mode = _FILE_WRITERS.get(writer_class) if writer_class is not None else None
    if expected is None and (writer_class is None or mode is None):
        return can.Logger(str(path))
    if writer_class is not None and mode is not None:
        file = _open_checked(path, option, expected, mode)
        make_writer: Callable[..., MessageWriter] = writer_class  # (typed for names only)
        try:
            return make_writer(file=file)
        except BaseException:
            file.close()
            raise
    writer = can.Logger(str(path))
    fileno = getattr(getattr(writer, "file", None), "fileno", None)
    try:
        opened = os.fstat(fileno()) if callable(fileno) else os.stat(path)
        same = (opened.st_dev, opened.st_ino) == expected
    except (OSError, ValueError):  # io.UnsupportedOperation is both
        same = False
    if not same:
        with contextlib.suppress(OSError, ValueError):
            writer.stop()
        raise VbusError(
            f"{option} {os.fspath(path)}: the file opened is not the one created there "
            "(replaced in between); log elsewhere"
        )
    return writer


def log_suffix_problem(path: str | os.PathLike[str]) -> str | None:
    """What is wrong with ``path``'s suffix for a log (None: one of :data:`LOG_SUFFIXES`): the
    command line alone decides it, so a tool reports it as a usage error."""
    suffix = Path(path).suffix.lower()
    if suffix in LOG_SUFFIXES:
        return None
    kinds = [f"{k} ({v})" for k, v in LOG_SUFFIXES.items()]
    what = f"unsupported suffix {suffix!r}" if suffix else "no suffix"
    return f"{what}; use {', '.join(kinds[:-1])} or {kinds[-1]}"


def check_log_path(path: str | os.PathLike[str], option: str = "--log") -> None:
    """Check a ``--log`` path: a suffix of :data:`LOG_SUFFIXES`, a writable directory, no link
    or file another user planted in a shared directory (:func:`check_planted_log`).

    Raises
    ------
    VbusError
        E.g. ``"--log ecu.txt: unsupported suffix '.txt'; use .log (candump -L), .asc
        (Vector ASC) or .blf (Vector BLF)"``.
    """
    problem = log_suffix_problem(path)
    if problem is not None:
        raise VbusError(f"{option} {os.fspath(path)}: {problem}")
    check_output_file(path, option)
    check_planted_log(path, option)


def write_log(
    frames: SimResult | Iterable[LoggedFrame],
    path: str | Path,
    *,
    channel: str = DEFAULT_CHANNEL,
) -> int:
    """Write frames (a run's ``log``) with timestamps ``time_ns / 1e9`` seconds.

    Parameters
    ----------
    frames : SimResult or iterable of LoggedFrame
        What to write, in order; a `SimResult` writes its ``log``.
    path : str or Path
        Output file; its suffix picks the format.
    channel : str
        Channel name on every line.

    Returns
    -------
    int
        Frames written.

    Raises
    ------
    VbusError
        Unknown suffix, a file that cannot be written, or a link or file another user planted
        at ``path`` in a shared directory (:func:`open_log_writer`).
    """
    records = frames.log if isinstance(frames, SimResult) else frames
    count = 0
    try:
        writer = open_log_writer(path)
    except ValueError as exc:
        raise VbusError(f"{path}: {exc}") from None
    except OSError as exc:
        raise VbusError(f"{path}: cannot write: {exc.strerror}") from None
    try:
        with writer:
            for record in records:
                # Simulated time starts at 0; a monitor on the bus sees every frame as received.
                writer.on_message_received(
                    to_message(record.frame, record.time_ns / 1e9, channel=channel, is_rx=True)
                )
                count += 1
    except OSError as exc:  # (a full disk, an I/O error): the file is left incomplete
        file = getattr(writer, "file", None)
        if file is not None:  # (BLF's stop raises before it closes its file)
            with contextlib.suppress(OSError, ValueError):
                file.close()
        raise VbusError(
            f"{path}: cannot write: {exc.strerror or exc} (after {count} frames: the file is "
            "incomplete)"
        ) from None
    return count


def read_log(path: str | Path) -> list[tuple[int, Frame]]:
    """Read a log back as (time in ns, frame) pairs, the times rounded to the nanosecond.

    Raises
    ------
    VbusError
        As :func:`read_messages`, or a frame that is not a classic data frame.
    """
    try:
        return [(round(msg.timestamp * 1e9), from_message(msg)) for msg in read_messages(path)]
    except ValueError as exc:
        raise VbusError(f"{path}: {exc}") from None


def read_messages(path: str | os.PathLike[str]) -> list[can.Message]:
    """The messages of a log of :data:`LOG_SUFFIXES` format (by suffix), in file order, as
    python-can's reader of the format gives them.

    Raises
    ------
    VbusError
        Another suffix; a file that cannot be read or is not a regular file (a FIFO would
        block, a device never end); or one that is not a log of its format (a line, a record
        or a header that does not parse).

    A text log (``.log``, ``.asc``) whose last line is unterminated after complete ones is read
    without that line, with a warning: a file read while it is written, or cut off by a
    SIGKILL or a power loss, ends in part of a record (the writer's buffer reaches the file in
    pieces that do not end at a line). Any other line that does not parse is an error.
    """
    suffix = Path(path).suffix.lower()
    if suffix not in LOG_SUFFIXES:
        raise VbusError(f"{path}: cannot read: not a log (.log, .asc or .blf)")
    # Each reader of these formats takes an open file as well as a name (typed for a name).
    reader_class: Any = MESSAGE_READERS[suffix]
    try:
        with open_regular_file(path) as raw:
            if issubclass(reader_class, BinaryIOMessageReader):
                file: IO[Any] = raw
            else:
                # Text readers in the locale's encoding, as python-can opens a name.
                text = _without_torn_line(raw, path)
                file = io.TextIOWrapper(text, encoding=locale.getpreferredencoding(False))
            with reader_class(file) as reader:
                return list(reader)
    except OSError as exc:
        raise VbusError(f"{path}: cannot read: {exc.strerror or one_line(exc)}") from None
    # ValueError (UnicodeDecodeError too): a bad line; struct.error: a record cut short.
    except (ValueError, struct.error, BLFParseError) as exc:
        raise VbusError(f"{path}: not a {LOG_SUFFIXES[suffix]} log: {one_line(exc)}") from None


#: How much of a text log's end :func:`_without_torn_line` reads at a time (bytes).
_TAIL_CHUNK = 4096


def _without_torn_line(raw: IO[bytes], path: str | os.PathLike[str]) -> IO[bytes]:
    """``raw`` (at its start), or its content up to its last newline if it ends in an
    unterminated line after one that is complete (warned about: :func:`read_messages`)."""
    end = raw.seek(0, os.SEEK_END)
    cut = end
    while cut > 0:  # back from the end to the last newline (a torn line is short)
        start = max(0, cut - _TAIL_CHUNK)
        raw.seek(start)
        chunk = raw.read(cut - start)
        if cut == end and chunk.endswith(b"\n"):
            break  # the usual case: the file ends at a line
        newline = chunk.rfind(b"\n")
        if newline >= 0:
            cut = start + newline + 1
            break
        cut = start
    raw.seek(0)
    if cut in (0, end):
        return raw  # ends at a line, or is one line without an end: read as it is
    log.warning(
        "%s: its last line has no line end (cut off mid-write, which may have shortened it "
        "into another frame, or a writer that ends without one): ignored (%d bytes)",
        os.fspath(path),
        end - cut,
    )
    return io.BytesIO(raw.read(cut))


#: :class:`TimeOrderedLog` writes a frame once one stamped this much later was recorded (s).
REORDER_HORIZON_S = 0.1
#: :class:`TimeOrderedLog` holds at most this many records: past it, the oldest is written at
#: once (counted in ``written_early``). A classic CAN bus at 1 Mbit/s fills the wall-clock
#: runner's 0.1 s (horizon and flush period) with at most about 2 000 frames, a udp_multicast
#: flood read as fast as this process can with some thousands; what holds more has stamps ahead
#: of the log's clock (a peer's own timebase passed on), which would otherwise be held, every
#: one, until that clock reached them.
REORDER_MAX_PENDING = 16_384


def flush_writer(writer: can.Listener) -> None:
    """Push what a python-can writer buffers to the operating system, the file valid as it is.

    A text writer (candump ``.log``, ``.asc``) only needs its file flushed. python-can's
    ``BLFWriter`` also holds its objects in memory until a container of 128 KiB is full: the
    buffered objects are written as one (smaller) container, and the file header, which holds
    the start time every object's timestamp is relative to (and the object count), is rewritten,
    so that a file cut off after this point (SIGKILL) reads back with the right timestamps.
    A writer of another kind is left alone.
    """
    if isinstance(writer, can.BLFWriter):
        before = writer.file.tell()
        writer._flush()  # the only way to close a container before it is full
        end = writer.file.tell()
        if end != before and writer.file.seekable():
            writer.file.seek(0)
            writer._write_header(end)  # as BLFWriter.stop() does
            writer.file.seek(end)
    file = getattr(writer, "file", None)
    if file is not None and not file.closed:
        file.flush()


#: What a python-can writer raises when its file fails (a full disk: ``OSError``; a file
#: closed under it: ``ValueError``; a record a binary writer cannot pack: ``struct.error``).
_WRITE_FAILURES = (OSError, ValueError, struct.error)


class TimeOrderedLog:
    """A python-can writer that is fed in processing order and writes in timestamp order.

    A wall-clock node logs frames as it handles them. A frame that reached the socket while
    the node was answering an earlier one carries an earlier receive stamp than that answer,
    but is read (and logged) after it; written as fed, the log would step back in time by
    the node's processing time (tens of µs, up to ms on a loaded host), which ``canplayer``
    and plotting tools do not expect. So records wait in a heap until one stamped
    :data:`REORDER_HORIZON_S` later has come in, or :meth:`flush` is called with a time that
    far on, and :meth:`stop` writes the rest: every record is written, in timestamp order
    (feeding order at equal stamps), unless one was held back longer than the horizon.

    Bounded: at most :data:`REORDER_MAX_PENDING` records are held; one more writes the oldest
    held at once, before its horizon has passed (counted in :attr:`written_early`: written,
    but a record fed later with an earlier stamp then follows it in the file).

    A text log (candump ``.log``, ``.asc``: a python-can text writer on a seekable file) that
    fails to be written is cut back to where its last successful :meth:`flush` left it
    (:meth:`stop`, :meth:`abandon`): a full disk takes part of a buffer, which ends in the
    middle of a line that would make readers refuse the whole file (or, in ASC, read a wrong
    frame). The file then holds whole lines only, exactly the records fed before that flush
    but those it held back (:attr:`not_on_disk` counts the others). The records of an ASC
    file need its header only, not its footer; the header is written at the first flush
    with the first records (a file cut before it is empty: no records, which reads back).

    Parameters
    ----------
    writer
        The python-can writer (``can.Logger(path)``); stopped by :meth:`stop`.
    horizon_s
        How far behind the newest stamp (or the time given to :meth:`flush`) a record is
        written (s).
    """

    def __init__(self, writer: can.Listener, horizon_s: float = REORDER_HORIZON_S) -> None:
        self._writer = writer
        self._horizon_s = horizon_s
        self._pending: list[tuple[float, int, can.Message]] = []
        self._fed = 0
        self._on_disk = 0  # records fed that the last flush pushed to the operating system
        # The text file's length (bytes) after the last successful flush, all of it whole
        # lines: what a failure cuts it back to. None: not a text log on a seekable file.
        self._flushed_bytes: int | None = 0 if _cuttable(writer) else None
        self._newest_s = float("-inf")
        #: Records were fed since the last :meth:`flush` that left nothing pending.
        self.dirty = False
        #: Records written before their horizon had passed, the log holding
        #: :data:`REORDER_MAX_PENDING` (class docstring).
        self.written_early = 0

    def __call__(self, msg: can.Message) -> None:
        """Record ``msg``; write every record older than the horizon."""
        heappush(self._pending, (msg.timestamp, self._fed, msg))
        self._fed += 1
        self.dirty = True
        if msg.timestamp > self._newest_s:
            self._newest_s = msg.timestamp
        limit = self._newest_s - self._horizon_s
        pending, write = self._pending, self._writer
        while pending and pending[0][0] <= limit:
            write(heappop(pending)[2])
        if len(pending) > REORDER_MAX_PENDING:
            self.written_early += 1
            write(heappop(pending)[2])

    @property
    def pending(self) -> int:
        """Records held back (at most :data:`REORDER_MAX_PENDING`)."""
        return len(self._pending)

    @property
    def not_on_disk(self) -> int:
        """Records fed since the last :meth:`flush` that succeeded: held back, or given to the
        writer but maybe still in its buffers (all of them are lost if the file fails now)."""
        return self._fed - self._on_disk

    def flush(self, now_s: float) -> None:
        """Write every record stamped at least the horizon before ``now_s`` (the bus's clock,
        s), then push the writer's buffers to the operating system (:func:`flush_writer`):
        the file then holds every record older than ``now_s`` minus the horizon."""
        limit = now_s - self._horizon_s
        pending, write = self._pending, self._writer
        while pending and pending[0][0] <= limit:
            write(heappop(pending)[2])
        flush_writer(write)
        if self._flushed_bytes is not None:
            self._flushed_bytes = write.file.tell()  # type: ignore[attr-defined]
        self._on_disk = self._fed - len(pending)
        self.dirty = bool(pending)

    def abandon(self) -> None:
        """:meth:`stop` after the file has failed: what it can still write is written, and
        the file is closed whatever that raises (a writer whose last flush fails, BLF's, would
        leave its file descriptor open); a text log whose writes fail again is cut back to its
        last flush (class docstring)."""
        try:
            self.stop()
        except _WRITE_FAILURES:
            file = getattr(self._writer, "file", None)
            if file is not None:
                with contextlib.suppress(OSError, ValueError):
                    file.close()  # (closes the descriptor even when its flush fails)

    def stop(self) -> None:
        """Write what is held back, in order, then stop (flush and close) the writer; if that
        raises, a text log is cut back to its last flush (class docstring) and it is raised."""
        keep = self._keep_descriptor()
        try:
            while self._pending:
                self._writer(heappop(self._pending)[2])
            self._writer.stop()
        except _WRITE_FAILURES:
            if keep is not None and self._flushed_bytes is not None:
                _cut_back(keep, self._flushed_bytes)
            raise
        finally:
            if keep is not None:
                os.close(keep)

    def _keep_descriptor(self) -> int | None:
        """A descriptor of the text log's file that outlives the writer's closing (to cut it
        back after a failed one); None for another log, or a file already closed."""
        if self._flushed_bytes is None:
            return None
        try:
            return os.dup(self._writer.file.fileno())  # type: ignore[attr-defined]
        except (OSError, ValueError):  # (a file closed by a failed stop: cut back already)
            return None


def _cuttable(writer: can.Listener) -> bool:
    """Whether ``writer`` writes whole lines to a seekable file, which it began empty (as
    :func:`open_log_writer` and python-can's writers open one): a :class:`TimeOrderedLog`
    can cut it back."""
    file = getattr(writer, "file", None)
    if not isinstance(writer, TextIOMessageWriter) or file is None:
        return False
    try:
        return bool(file.seekable())
    except (OSError, ValueError):
        return False


def _cut_back(fd: int, length: int) -> None:
    """Truncate the file open on ``fd`` to ``length`` bytes if it is longer; a file that
    cannot be truncated (a device) is left as it is. A truncation frees space: it works on a
    full disk."""
    with contextlib.suppress(OSError):
        if os.fstat(fd).st_size > length:
            os.ftruncate(fd, length)
