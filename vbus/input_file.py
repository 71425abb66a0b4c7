"""Opening a file the user named as an input: a regular file, or one clear error.

A FIFO without a writer blocks ``open`` for reading until a writer comes (and a read of a
device or a FIFO can block for ever), so a tool given one at start-up would hang before it says
anything. :func:`open_regular_file` opens without blocking and checks the open descriptor
(``fstat``), so there is no window between a check and the open.
"""

from __future__ import annotations

import errno
import os
import stat
from typing import BinaryIO

__all__ = ["NOT_REGULAR", "NotRegularFileError", "open_regular_file"]

#: The ``strerror`` of :class:`NotRegularFileError`.
NOT_REGULAR = "not a regular file"


class NotRegularFileError(OSError):
    """The path names a FIFO, a directory, a device or a socket, not a regular file."""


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
        return os.fdopen(fd, "rb")
    except BaseException:
        os.close(fd)
        raise
