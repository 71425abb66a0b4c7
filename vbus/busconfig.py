"""Open a python-can bus from flags or from python-can's own configuration, with clear errors.

The flags (interface, channel, bitrate) win; whatever they leave out comes from python-can's
configuration sources, in its order: ``can.rc``, the environment (``CAN_INTERFACE``,
``CAN_CHANNEL``, ``CAN_BITRATE``, ``CAN_CONFIG``), then the config file (the one given, or
``~/.canrc``, ``~/can.ini``, ...). A PCAN, Kvaser, Vector or SocketCAN adapter thus needs no code
change, only configuration.

``udp_multicast`` gets two fixes (MEASURED.md): a 4 MiB socket receive buffer, and the echo of
our own frames removed by :class:`EchoFilterBus`.
"""

from __future__ import annotations

import logging
import os
import re
import secrets
import socket
from pathlib import Path
from typing import Any

import can

from vbus.clock import monotonic_s
from vbus.errors import VbusError

log = logging.getLogger(__name__)

#: Receive buffer asked for on udp_multicast: without it a host stall of ~100 ms overflows the
#: default (about 256 datagrams) and frames are lost (MEASURED.md).
UDP_RCVBUF_BYTES = 4 * 1024 * 1024

#: Interfaces whose python-can backend has no usable default channel.
NEEDS_CHANNEL = frozenset({"socketcan", "slcan", "serial", "vector", "seeedstudio", "robotell"})

_UNKNOWN_INTERFACE = re.compile(r'Unknown interface type "(?P<name>.*)"')


class BusConfigError(VbusError):
    """A bus configuration that cannot work; ``str()`` is one line for the user."""


def open_bus(
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
    *,
    config_file: str | os.PathLike[str] | None = None,
    context: str | None = None,
    drop_own_echo: bool = True,
) -> can.BusABC:
    """Open a python-can bus; missing settings come from python-can's configuration.

    Parameters
    ----------
    interface, channel, bitrate
        python-can interface name, channel, bit rate (bit/s); ``None`` = from the configuration.
    config_file
        A python-can configuration file (INI, ``[default]`` section or ``context``) read instead
        of the default locations.
    context
        Configuration section / environment suffix (python-can's ``config_context``).
    drop_own_echo
        On ``udp_multicast`` wrap the bus in :class:`EchoFilterBus` (the bus otherwise
        receives every frame it sends).

    Returns
    -------
    can.BusABC
        The open bus; the caller shuts it down.

    Raises
    ------
    BusConfigError
        Unknown or missing interface, missing channel, unreadable config file, or a bus that
        cannot be opened.
    """
    given: dict[str, Any] = {"interface": interface, "channel": channel, "bitrate": bitrate}
    given = {key: value for key, value in given.items() if value is not None}
    if config_file is not None and not Path(config_file).is_file():
        raise BusConfigError(f"cannot read bus config file {os.fspath(config_file)!r}")
    try:
        config = dict(can.util.load_config(path=config_file, config=given, context=context))
    except can.CanInterfaceNotImplementedError as exc:
        match = _UNKNOWN_INTERFACE.search(str(exc))
        if match is None or match["name"] == "None":
            raise BusConfigError(
                "no CAN interface given: use -i/--interface, --bus-config or CAN_INTERFACE"
            ) from exc
        known = ", ".join(sorted(can.VALID_INTERFACES))
        raise BusConfigError(
            f"unknown CAN interface {match['name']!r} (python-can knows: {known})"
        ) from exc
    except (ValueError, TypeError) as exc:
        raise BusConfigError(f"bad bus configuration: {_one_line(exc)}") from exc
    name = str(config["interface"])
    if config.get("channel") in (None, "") and name in NEEDS_CHANNEL:
        raise BusConfigError(f"interface {name!r} needs a channel: use -c/--channel")
    try:
        bus = can.Bus(ignore_config=True, **config)
    except Exception as exc:  # python-can backends raise anything from OSError to ImportError
        where = f" channel {config['channel']!r}" if config.get("channel") is not None else ""
        raise BusConfigError(f"cannot open {name} bus{where}: {_one_line(exc)}") from exc
    if name == "udp_multicast":
        enlarge_receive_buffer(bus)
        if drop_own_echo:
            return EchoFilterBus(bus)
    return bus


def enlarge_receive_buffer(bus: can.BusABC, size: int = UDP_RCVBUF_BYTES) -> int:
    """Enlarge a udp_multicast bus's socket receive buffer; return the size the kernel granted.

    python-can has no option for it; the socket lives at ``bus._multicast._socket``
    (``can.interfaces.udp_multicast.bus.GeneralPurposeUdpMulticastBus``). ``SO_RCVBUFFORCE``
    (root) passes ``net.core.rmem_max``; otherwise ``SO_RCVBUF`` is capped by it.

    Returns
    -------
    int
        The granted buffer size in bytes (the kernel reports twice the payload size), or 0 when
        the bus exposes no socket.
    """
    sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
    if not isinstance(sock, socket.socket):
        log.debug("bus %s exposes no socket; receive buffer left as is", bus)
        return 0
    force = getattr(socket, "SO_RCVBUFFORCE", None)
    try:
        if force is None:
            raise PermissionError
        sock.setsockopt(socket.SOL_SOCKET, force, size)
    except PermissionError:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, size)
    granted = int(sock.getsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF))
    if granted < size:
        log.warning(
            "udp_multicast receive buffer is %d bytes, asked for %d (raise net.core.rmem_max)",
            granted,
            size,
        )
    return granted


class EchoFilterBus(can.BusABC):
    """Wrap a bus that receives its own frames back (udp_multicast) and drop those echoes.

    Method: a per-bus marker. Every frame sent carries ``channel = marker``, a random token
    unique to this bus object (udp_multicast transmits ``Message.channel`` in its datagram; its
    receive side replaces only the timestamp). A received frame whose channel equals the marker
    is our own echo and is dropped and counted in :attr:`own_echoes_dropped`. A peer's frame,
    even with identical id and data, carries the peer's marker (or python-can's ``None``) and is
    always delivered. Remembering sent payloads instead would be ambiguous exactly when a peer
    sends the same bytes.

    The marker has no spaces and is not a number, so a third-party ``python -m can.logger``
    writes it as the channel column of a candump line that ``cantools decode`` still parses.

    Parameters
    ----------
    inner
        The open bus; shut down together with this wrapper.
    marker
        The channel marker; default ``"vbus"`` + pid + random hex.
    """

    def __init__(self, inner: can.BusABC, marker: str | None = None) -> None:
        self._inner = inner
        self.marker = marker or f"vbus{os.getpid()}x{secrets.token_hex(4)}"
        self.own_echoes_dropped = 0
        #: Sends a message that already carries :attr:`marker` (``WallRunner`` builds them so):
        #: the inner bus's own ``send``, one call and one test less than :meth:`send`.
        self.send_marked = inner.send
        self.channel_info = f"{inner.channel_info} (own echo dropped)"
        self._can_protocol = inner.protocol
        # The inner bus is read through its _recv_internal when it keeps python-can's template
        # (recv() is BusABC's, _recv_internal its own): see _recv_one.
        cls = type(inner)
        self._direct = cls.recv is can.BusABC.recv and (
            cls._recv_internal is not can.BusABC._recv_internal
        )
        super().__init__(channel=inner.channel_info)

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` marked as ours (the caller's message object is not modified).

        A message that already carries :attr:`marker` as its channel (``WallRunner`` builds
        them so) is sent as it is; any other is sent as a marked copy.
        """
        if msg.channel == self.marker:
            self._inner.send(msg, timeout)
            return
        marked = can.Message(
            timestamp=msg.timestamp,
            arbitration_id=msg.arbitration_id,
            is_extended_id=msg.is_extended_id,
            is_remote_frame=msg.is_remote_frame,
            is_error_frame=msg.is_error_frame,
            channel=self.marker,
            dlc=msg.dlc,
            data=msg.data,
            is_fd=msg.is_fd,
            bitrate_switch=msg.bitrate_switch,
            error_state_indicator=msg.error_state_indicator,
        )
        self._inner.send(marked, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Receive the next frame that is not our own echo (None when ``timeout`` runs out).

        BusABC's generic loop, specialised (when no filters are set on this wrapper): it
        would add a logging call and a filter test to every frame, on the reaction path (frame
        in -> answer out). As there, an echo does not end the wait: the time left is waited.
        """
        if self._filters is not None:
            return super().recv(timeout)
        start = monotonic_s()
        left = timeout
        while True:
            msg, echo = self._recv_one(left)
            if not echo:
                return msg
            if timeout is not None:
                left = timeout - (monotonic_s() - start)
                if left <= 0:
                    return None

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # An echo returns (None, False): BusABC.recv then waits again for the time left.
        return self._recv_one(timeout)[0], False

    def _recv_one(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        """One read of the inner bus: (frame or None, whether it was our echo, dropped)."""
        inner = self._inner
        if self._direct and inner._filters is None:
            # The inner bus's own read: its recv() would only add a second BusABC.recv loop
            # (clock reads, filter test, logging) on every frame; filtering is ours.
            msg, _ = inner._recv_internal(timeout)
        else:
            msg = inner.recv(timeout)
        if msg is not None and msg.channel == self.marker:
            self.own_echoes_dropped += 1
            return None, True
        return msg, False

    def fileno(self) -> int:
        """The inner bus's file descriptor (for ``select``), or -1."""
        return int(self._inner.fileno())

    def shutdown(self) -> None:
        """Shut down the wrapper and the inner bus."""
        super().shutdown()
        self._inner.shutdown()


def _one_line(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or type(exc).__name__
    cause = exc.__cause__
    if cause is not None and str(cause) and str(cause) not in text:
        text += f" ({' '.join(str(cause).split())})"
    return text
