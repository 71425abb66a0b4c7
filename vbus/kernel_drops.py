"""What the kernel dropped at a bus's own receive socket, before the process could read it.

A socket whose receive buffer is full (a flood, a process stalled or stopped) makes the kernel
drop what arrives: the process never sees those frames, and python-can counts none of them.
Linux keeps one counter per socket (``sk_drops``), 0 when the socket is made. Where it is read:

udp_multicast
    The ``drops`` column of the socket's line in ``/proc/net/udp`` (IPv4) or ``/proc/net/udp6``
    (IPv6), those of the reading process's network namespace, the line found by the socket's
    inode (:func:`proc_net_udp_drops`). The socket is python-can's
    (:func:`vbus.busconfig.udp_multicast_socket`).
socketcan
    ``getsockopt(SOL_SOCKET, SO_MEMINFO)``, its ``SK_MEMINFO_DROPS`` entry
    (:func:`meminfo_drops`): the very counter that ``SO_RXQ_OVFL`` would attach to each frame
    received, which python-can does not ask for (its ``recvmsg`` makes room for the timestamp
    only). Read this way, python-can's receive path is left as it is. The socket is
    ``SocketcanBus.socket``.
any other interface
    Not measurable (None): ``virtual`` has no socket; ``serial`` and vendor adapters keep their
    overruns, if at all, in their drivers, which are not read.

A reading that fails (a file missing or unreadable, a line that does not parse, the socket's
line not found, a socket option refused) is "not measurable" (None), never an exception: the
count must not end a run. Only the two readings at the edges of a run (and those a tool asks
for, a live summary) touch the kernel: nothing on the path of a frame.
"""

from __future__ import annotations

import logging
import os
import platform
import socket
import struct
import sys
from collections.abc import Callable

import can

from vbus.busconfig import EchoFilterBus, udp_multicast_socket

log = logging.getLogger(__name__)

#: The per-socket UDP tables of the process's network namespace, by address family.
PROC_NET_UDP = {socket.AF_INET: "/proc/net/udp", socket.AF_INET6: "/proc/net/udp6"}

#: The header of those tables (Linux's ``udp4_seq_show``/``udp6_seq_show``); its
#: ``tx_queue rx_queue`` and ``tr tm->when`` are one column each in the socket lines.
_PROC_HEADER = [
    *("sl", "local_address", "rem_address", "st", "tx_queue", "rx_queue", "tr", "tm->when"),
    *("retrnsmt", "uid", "timeout", "inode", "ref", "pointer", "drops"),
]
_PROC_HEADER_V6 = [("remote_address" if name == "rem_address" else name) for name in _PROC_HEADER]
#: Columns of a socket line, and where its inode and drops are.
_PROC_COLUMNS = 13
_INODE_COLUMN = 9
_DROPS_COLUMN = 12

#: ``SO_MEMINFO``: the value of Linux's generic socket options (most architectures); parisc
#: and sparc number their options otherwise (and Python names none of them).
SO_MEMINFO: int | None = getattr(socket, "SO_MEMINFO", None) or (
    55
    if sys.platform.startswith("linux") and not platform.machine().startswith(("parisc", "sparc"))
    else None
)
#: ``SK_MEMINFO_DROPS``: its index in the ``u32`` array ``SO_MEMINFO`` returns.
SK_MEMINFO_DROPS = 8


def proc_net_udp_drops(text: str, inode: int) -> int | None:
    """The ``drops`` of the socket with ``inode`` in ``text``, a ``/proc/net/udp`` or
    ``/proc/net/udp6`` table; None if the header is not the one known, the socket has no line,
    or its line does not parse.
    """
    lines = text.splitlines()
    if not lines or lines[0].split() not in (_PROC_HEADER, _PROC_HEADER_V6):
        return None
    wanted = str(inode)
    for line in lines[1:]:
        columns = line.split()
        if len(columns) > _INODE_COLUMN and columns[_INODE_COLUMN] == wanted:
            if len(columns) != _PROC_COLUMNS or not columns[0].endswith(":"):
                return None
            drops = columns[_DROPS_COLUMN]
            return int(drops) if drops.isdecimal() else None
    return None


def udp_drops(sock: socket.socket, inode: int) -> int | None:
    """The kernel's drops at UDP socket ``sock`` (inode ``inode``), from the table of its
    family in :data:`PROC_NET_UDP` (None: not measurable)."""
    path = PROC_NET_UDP.get(sock.family)
    if path is None:
        return None
    try:
        with open(path, encoding="ascii", errors="replace") as table:
            text = table.read()
    except OSError:
        return None
    return proc_net_udp_drops(text, inode)


def meminfo_drops(sock: socket.socket) -> int | None:
    """The kernel's drops at ``sock`` from ``SO_MEMINFO`` (None: not measurable here)."""
    if SO_MEMINFO is None:
        return None
    size = struct.calcsize("=I") * (SK_MEMINFO_DROPS + 1)
    try:
        raw = sock.getsockopt(socket.SOL_SOCKET, SO_MEMINFO, size)
    except (OSError, ValueError):  # an older kernel, a socket closed
        return None
    if len(raw) < size:
        return None
    return int(struct.unpack_from("=I", raw, struct.calcsize("=I") * SK_MEMINFO_DROPS)[0])


def _socketcan_socket(bus: can.BusABC) -> socket.socket | None:
    """python-can's ``SocketcanBus.socket``, if ``bus`` is one (a CAN socket)."""
    sock = getattr(bus, "socket", None)
    family = getattr(socket, "AF_CAN", None)
    if isinstance(sock, socket.socket) and family is not None and sock.family == family:
        return sock
    return None


def drop_reader(bus: can.BusABC) -> Callable[[], int | None] | None:
    """A function that reads the kernel's drops at ``bus``'s receive socket so far (None when
    a reading fails), or None for a bus whose drops are not measurable (module docstring).

    A bus behind :class:`vbus.busconfig.EchoFilterBus` is read through it."""
    if isinstance(bus, EchoFilterBus):
        bus = bus.inner
    udp = udp_multicast_socket(bus)
    if udp is not None and udp.family in PROC_NET_UDP:
        try:
            inode = os.fstat(udp.fileno()).st_ino
        except (OSError, ValueError):
            return None
        return lambda: udp_drops(udp, inode)
    can_socket = _socketcan_socket(bus)
    if can_socket is not None:
        return lambda: meminfo_drops(can_socket)
    return None


class KernelDrops:
    """The kernel's drops at ``bus``'s receive socket since this object was made.

    Parameters
    ----------
    bus
        An open python-can bus (or :class:`vbus.busconfig.EchoFilterBus`).
    """

    def __init__(self, bus: can.BusABC) -> None:
        self._read = drop_reader(bus)
        self._start = None if self._read is None else self._read()
        if self._read is not None and self._start is None:
            log.debug("bus %s: kernel drops not readable", bus)

    def since_start(self) -> int | None:
        """Drops since this object was made; None: not measurable on this bus (or the
        reading failed)."""
        if self._read is None or self._start is None:
            return None
        now = self._read()
        return None if now is None else max(0, now - self._start)
