"""Opening a file the user named as an input: a regular file, or one clear error.

A FIFO without a writer blocks ``open`` for reading until a writer comes (and a read of a
device or a FIFO can block for ever), so a tool given one at start-up would hang before it says
anything. :func:`open_regular_file` opens without blocking and checks the open descriptor
(``fstat``), so there is no window between a check and the open. A regular file can still be
far larger than its kind ever is (a sparse file, a log named as a config):
:func:`read_regular_file` refuses one over a limit before reading it.
"""

from __future__ import annotations

import errno
import os
import stat
from typing import BinaryIO

__all__ = [
    "NOT_REGULAR",
    "FileTooLargeError",
    "NotRegularFileError",
    "NotTextError",
    "open_regular_file",
    "read_bounded",
    "read_regular_file",
    "read_regular_text",
    "utf8_text",
]

#: The ``strerror`` of :class:`NotRegularFileError`.
NOT_REGULAR = "not a regular file"


class NotRegularFileError(OSError):
    """The path names a FIFO, a directory, a device or a socket, not a regular file."""


class NotTextError(OSError):
    """The file is not UTF-8 text (``strerror``: ``"not UTF-8 text (byte 0xfd at offset 35)"``,
    the first byte that is not, rather than Python's codec message)."""


class FileTooLargeError(OSError):
    """The file is larger than the limit for its kind (``strerror``: ``"larger than N bytes"``)."""


def open_regular_file(path: str | os.PathLike[str]) -> BinaryIO:
    """``path`` opened for reading in binary mode, if it is a regular file.

    Raises
    ------
    NotRegularFileError
        ``path`` is not a regular file (``strerror`` :data:`NOT_REGULAR`); nothing is left open.
    OSError
        ``path`` cannot be opened (missing, no permission...).
    """
    name = os.fspath(path)
    # O_NONBLOCK: opening a FIFO returns at once instead of waiting for a writer; it has no
    # effect on a regular file's reads.
    fd = os.open(name, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    try:
        if not stat.S_ISREG(os.fstat(fd).st_mode):
            raise NotRegularFileError(errno.EINVAL, NOT_REGULAR, name)
        # open() on the checked descriptor rather than os.fdopen: the file's ``name`` is the path.
        return open(name, "rb", opener=lambda _name, _flags: fd)
    except BaseException:
        os.close(fd)
        raise


def read_regular_file(path: str | os.PathLike[str], max_bytes: int) -> bytes:
    """The bytes of ``path``, a regular file of at most ``max_bytes`` bytes.

    Raises
    ------
    NotRegularFileError
        ``path`` is not a regular file (:func:`open_regular_file`).
    FileTooLargeError
        It holds more than ``max_bytes`` bytes: refused from its size, unread (also one that
        grows past the limit while it is read).
    OSError
        ``path`` cannot be opened or read (missing, no permission...).
    """
    with open_regular_file(path) as handle:
        return read_bounded(handle, max_bytes)


def read_bounded(handle: BinaryIO, max_bytes: int) -> bytes:
    """The rest of ``handle``, a regular file opened by :func:`open_regular_file`, if it is
    at most ``max_bytes`` bytes.

    Raises
    ------
    FileTooLargeError
        The file holds more than ``max_bytes`` bytes (as :func:`read_regular_file`).
    """
    if os.fstat(handle.fileno()).st_size <= max_bytes:
        data = handle.read(max_bytes + 1)
        if len(data) <= max_bytes:
            return data
    mib, rest = divmod(max_bytes, 1 << 20)
    limit = f"{mib} MiB" if mib and not rest else f"{max_bytes} bytes"
    raise FileTooLargeError(errno.EFBIG, f"larger than {limit}", os.fspath(handle.name))


def read_regular_text(path: str | os.PathLike[str], max_bytes: int) -> str:
    """The UTF-8 text of ``path``, a regular file of at most ``max_bytes`` bytes.

    Raises
    ------
    NotTextError
        Its bytes are not UTF-8.
    OSError
        As :func:`read_regular_file`.
    """
    return utf8_text(read_regular_file(path, max_bytes), path)


def utf8_text(raw: bytes, path: str | os.PathLike[str]) -> str:
    """``raw``, the bytes read of ``path``, as UTF-8 text: what :func:`read_regular_text`
    gives, for a reader that checks the open file itself before reading it
    (:func:`read_bounded`).

    Raises
    ------
    NotTextError
        ``raw`` is not UTF-8.
    """
    try:
        return raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        bad = f"byte 0x{raw[exc.start]:02x} at offset {exc.start}"
        raise NotTextError(errno.EILSEQ, f"not UTF-8 text ({bad})", os.fspath(path)) from None
