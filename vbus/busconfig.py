"""Open a python-can bus from flags or from python-can's own configuration, with clear errors.

The bus settings come from the flags, a ``--bus-config`` file, the environment and
python-can's default configuration files; :func:`resolve_bus_settings` does the resolution (no
bus is opened) and its docstring is the one statement of the precedence; :func:`open_bus` opens
the bus the resolved settings describe. A PCAN, Kvaser, Vector or SocketCAN adapter thus needs
no code change, only configuration.

``udp_multicast`` gets three fixes: a 4 MiB socket receive buffer (:data:`UDP_RCVBUF_BYTES`),
the echo of our own frames removed by :class:`EchoFilterBus`, and datagrams unpacked by
:func:`unpack_datagram` (:class:`ScreenedUdpMulticastBus`), which refuses a ``data`` field that
python-can's own unpacking would take as a size to allocate. On ``serial`` a garbled frame is
undecodable input, not an interface error, and a receive on a serial device lasts the
caller's timeout, not the port's (:class:`ScreenedSerialBus`).
"""

from __future__ import annotations

import collections
import configparser
import contextlib
import json
import logging
import os
import secrets
import select
import socket
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any

import can
import msgpack
from can.interfaces.serial.serial_can import SerialBus
from can.interfaces.udp_multicast import UdpMulticastBus

from vbus.clock import monotonic_s
from vbus.convert import copy_message
from vbus.errors import VbusError, one_line
from vbus.input_file import read_regular_text

log = logging.getLogger(__name__)

#: Receive buffer asked for on udp_multicast: without it a host stall of ~100 ms overflows the
#: default (about 256 datagrams) and frames are lost (docs/BENCHMARKS.md, measurements).
UDP_RCVBUF_BYTES = 4 * 1024 * 1024

#: The largest bus configuration file read (bytes); python-can's hold a few lines.
BUS_CONFIG_MAX_BYTES = 1 << 20

#: Interfaces whose python-can backend has no usable default channel: its bus class takes
#: ``channel`` without a default (socketcan's ``""`` names no interface), so without one it
#: would fail with a Python argument error instead of saying what to give.
NEEDS_CHANNEL = frozenset({
    "cantact", "etas", "gs_usb", "iscan", "ixxat", "kvaser", "neousys", "neovi", "nican",
    "robotell", "seeedstudio", "serial", "slcan", "socketcan", "socketcand", "systec", "vector",
})  # fmt: skip

#: python-can's environment variables for single settings (``CAN_CONFIG`` holds a JSON object).
_ENV_KEYS = {"interface": "CAN_INTERFACE", "channel": "CAN_CHANNEL", "bitrate": "CAN_BITRATE"}

#: Where the flags' values are said to come from.
FLAGS = "the command line"


class BusConfigError(VbusError):
    """A bus configuration that cannot work; ``str()`` is one line for the user."""


@dataclass(frozen=True)
class _Source:
    """One configuration source: its settings and, per setting, where it was read."""

    name: str
    values: dict[str, Any]
    origins: dict[str, str] = field(default_factory=dict)

    def origin(self, key: str) -> str:
        return self.origins.get(key, self.name)


@dataclass(frozen=True)
class BusSettings:
    """The resolved bus settings (see :func:`resolve_bus_settings`).

    Attributes
    ----------
    interface
        The python-can interface name.
    config
        The keyword arguments for ``can.Bus(ignore_config=True, **config)`` (interface and
        channel included; channel None = the backend's default).
    origins
        Per setting, where it came from: ``"the command line"``, ``"CAN_CHANNEL"``,
        ``"/etc/can.conf [default]"``, ...
    """

    interface: str
    config: dict[str, Any]
    origins: dict[str, str]


def default_config_files() -> list[str]:
    """python-can's default configuration files on this platform (``can.util.CONFIG_FILES``)."""
    return [str(name) for name in can.util.CONFIG_FILES]


def resolve_bus_settings(
    interface: str | None = None,
    channel: str | None = None,
    bitrate: int | None = None,
    *,
    config_file: str | os.PathLike[str] | None = None,
    context: str | None = None,
    environ: Mapping[str, str] | None = None,
    config_files: Sequence[str] | None = None,
) -> BusSettings:
    """Resolve the bus settings from the flags and the configuration; open nothing.

    The precedence of the bus settings (every tool's, the README links here). Sources, highest
    priority first:

    1. the flags (``interface``, ``channel``, ``bitrate``: ``-i -c -b``), then ``can.rc``;
    2. ``config_file`` (``--bus-config FILE``; it replaces 4.);
    3. the environment (``CAN_INTERFACE``, ``CAN_CHANNEL``, ``CAN_BITRATE``, ``CAN_CONFIG``,
       each first with the ``_<context>`` suffix);
    4. python-can's default files (``config_files``; ``can.util.CONFIG_FILES``: on Linux and
       macOS ``~/can.conf``, ``/etc/can.conf``, ``~/.can``, ``~/.canrc``, a later one
       overriding an earlier one; on Windows ``~/can.conf``, ``can.ini``, ``%APPDATA%\\can.ini``).

    In a file, the ``[<context>]`` section comes before ``[default]``. The interface
    is the one of the highest source that names one; every other setting (channel, bit rate,
    ``port``, ...) comes from that source or a higher one, or from a lower one that names the
    same interface or none (never from a source about another adapter).

    Parameters
    ----------
    interface, channel, bitrate
        The flags; ``None`` = not given.
    config_file
        The file named on the command line (INI, ``[default]`` section or ``context``).
    context
        Configuration section / environment suffix (python-can's ``config_context``).
    environ
        The environment (default ``os.environ``).
    config_files
        The default files (default :func:`default_config_files`, ``~`` expanded).

    Returns
    -------
    BusSettings
        The interface, the ``can.Bus`` keyword arguments and where each came from.

    Raises
    ------
    BusConfigError
        No interface anywhere, an unknown one, a missing channel, a bit rate that is not a
        positive integer, unreadable config file or ``CAN_CONFIG``, bad settings.
    """
    sources = _sources(
        interface,
        channel,
        bitrate,
        config_file=config_file,
        context=context,
        environ=os.environ if environ is None else environ,
        config_files=default_config_files() if config_files is None else config_files,
    )
    chosen = next((k for k, source in enumerate(sources) if "interface" in source.values), None)
    if chosen is None:
        raise BusConfigError(_no_interface_message(config_file, config_files, context))
    config: dict[str, Any] = {}
    origins: dict[str, str] = {}
    name = sources[chosen].values["interface"]
    # A lower source fills in only if it is about the same adapter (names the same interface,
    # or none): `-i pcan` takes the pcan channel of ~/.canrc, never a kvaser one.
    agreeing = [
        source for source in sources[chosen + 1 :] if source.values.get("interface", name) == name
    ]
    for source in [*sources[: chosen + 1], *agreeing]:  # the first value of a key wins
        for key, value in source.values.items():
            if key not in config:
                config[key] = value
                origins[key] = source.origin(key)
    name = config["interface"]
    if not isinstance(name, str) or name not in can.VALID_INTERFACES:
        known = ", ".join(sorted(can.VALID_INTERFACES))
        raise BusConfigError(
            f"unknown CAN interface {name!r}{_from(origins['interface'])} "
            f"(python-can knows: {known})"
        )
    if "bitrate" in config:
        config["bitrate"] = _check_bitrate(config["bitrate"], origins["bitrate"])
    config.setdefault("channel", None)
    try:
        config = dict(can.util._create_bus_config(config))
    except (ValueError, TypeError) as exc:
        raise BusConfigError(f"bad bus configuration: {one_line(exc)}") from exc
    if config.get("channel") is None and name in NEEDS_CHANNEL:
        raise BusConfigError(f"interface {name!r} needs a channel: use -c/--channel")
    return BusSettings(interface=name, config=config, origins=origins)


def open_bus(settings: BusSettings, *, drop_own_echo: bool = True) -> can.BusABC:
    """Open the bus ``settings`` describe (udp_multicast: receive buffer, echo filter, datagrams
    unpacked by :func:`unpack_datagram`).

    Parameters
    ----------
    settings
        From :func:`resolve_bus_settings` (which states the precedence).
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
        The bus cannot be opened (nothing is left open and nothing else is logged: a
        half-constructed bus is shut down first, so python-can logs no "was not properly shut
        down" warning later).
    """
    name = settings.interface
    channel = settings.config.get("channel")
    where = f" channel {channel!r}" if channel is not None else ""
    if channel is None and name == "udp_multicast":
        # python-can's default group is IPv6: a host or namespace that routes only IPv4
        # multicast fails with "No such device", which alone does not say what was tried.
        where = (
            f" (no -c: python-can's default group {UdpMulticastBus.DEFAULT_GROUP_IPv6}, IPv6;"
            f" an IPv4 group is given as -c {UdpMulticastBus.DEFAULT_GROUP_IPv4})"
        )
    try:
        bus = can.Bus(ignore_config=True, **settings.config)
        screened = _SCREENED.get(type(bus))
        if screened is not None:
            bus.__class__ = screened  # a subclass that only receives differently (_SCREENED)
    except Exception as exc:  # python-can backends raise anything from OSError to ImportError
        _shut_down_half_built(exc.__traceback__)
        raise BusConfigError(f"cannot open {name} bus{where}: {one_line(exc)}") from exc
    if name != "udp_multicast":
        return bus
    try:
        enlarge_receive_buffer(bus)
        return EchoFilterBus(bus) if drop_own_echo else bus
    except Exception as exc:
        bus.shutdown()
        raise BusConfigError(f"cannot set up {name} bus{where}: {one_line(exc)}") from exc


def _sources(
    interface: str | None,
    channel: str | None,
    bitrate: int | None,
    *,
    config_file: str | os.PathLike[str] | None,
    context: str | None,
    environ: Mapping[str, str],
    config_files: Sequence[str],
) -> list[_Source]:
    """The configuration sources, highest priority first (empty values left out)."""
    flags = {"interface": interface, "channel": channel, "bitrate": bitrate}
    sources = [
        _Source(FLAGS, _clean(flags)),
        _Source("can.rc", _clean(dict(can.rc))),
    ]
    sections = [context, "default"] if context and context != "default" else ["default"]
    if config_file is not None:
        path = os.fspath(config_file)
        sources += [_file_source([path], path, section) for section in sections]
    suffixes = [f"_{context}", ""] if context else [""]
    sources += [_environment_source(environ, suffix) for suffix in suffixes]
    if config_file is None:
        sources += [_file_source(config_files, None, section) for section in sections]
    return sources


def _file_source(files: Sequence[str], shown: str | None, section: str) -> _Source:
    """A section of INI files, a later file overriding an earlier one (as python-can reads)."""
    values: dict[str, Any] = {}
    origins: dict[str, str] = {}
    for name in files:
        parser = configparser.ConfigParser(interpolation=None)
        parser.optionxform = str  # type: ignore[assignment,method-assign]  # keep the case
        try:
            # Opened by us, not by ConfigParser.read: a FIFO or a device must be an error, not
            # a read that blocks. A default file that does not exist is skipped (as
            # ConfigParser.read skips it); the --bus-config file must exist.
            text = read_regular_text(os.path.expanduser(name), BUS_CONFIG_MAX_BYTES)
            parser.read_string(text, source=name)
        except FileNotFoundError as exc:
            if shown is not None:
                raise BusConfigError(
                    f"cannot read bus config file {name!r}: {exc.strerror}"
                ) from None
            continue
        except OSError as exc:
            raise BusConfigError(
                f"cannot read bus config file {name!r}: {exc.strerror or one_line(exc)}"
            ) from None
        except configparser.Error as exc:
            raise BusConfigError(f"cannot read bus config file {name!r}: {one_line(exc)}") from exc
        if not parser.has_section(section):
            continue
        found = _clean(dict(parser.items(section)))
        values.update(found)
        origins.update(dict.fromkeys(found, f"{shown or name} [{section}]"))
    return _Source(f"[{section}] of {shown or ', '.join(files)}", values, origins)


def _environment_source(environ: Mapping[str, str], suffix: str) -> _Source:
    """python-can's environment variables: ``CAN_CONFIG`` (JSON), then ``CAN_INTERFACE`` etc."""
    config_name = f"CAN_CONFIG{suffix}"
    values: dict[str, Any] = {}
    origins: dict[str, str] = {}
    text = environ.get(config_name)
    if text:
        try:
            loaded = json.loads(text)
        except (ValueError, RecursionError) as exc:  # (nested too deeply)
            raise BusConfigError(f"{config_name} is not valid JSON: {one_line(exc)}") from exc
        if not isinstance(loaded, dict):
            raise BusConfigError(f"{config_name} must be a JSON object, e.g. '{{\"fd\": true}}'")
        values = _clean(loaded)
        origins = dict.fromkeys(values, config_name)
    for key, variable in _ENV_KEYS.items():
        value = environ.get(variable + suffix)
        if value:
            values[key] = _cast(value)
            origins[key] = variable + suffix
    return _Source(f"CAN_*{suffix} environment", values, origins)


def _clean(values: dict[str, Any]) -> dict[str, Any]:
    """Drop unset values, cast strings (``"0"`` -> 0, as python-can does, flags included);
    legacy ``bustype`` becomes ``interface`` (as in python-can)."""
    cleaned = {
        key: _cast(value) for key, value in values.items() if value is not None and value != ""
    }
    bustype = cleaned.pop("bustype", None)
    if bustype is not None:
        cleaned.setdefault("interface", bustype)
    return cleaned


def _cast(value: Any) -> Any:
    return can.util.cast_from_string(value) if isinstance(value, str) else value


def _check_bitrate(value: Any, origin: str) -> int:
    if isinstance(value, int) and not isinstance(value, bool) and value > 0:
        return value
    if origin.startswith("CAN_BITRATE"):
        what = f"{origin}={str(value)!r}"
    else:
        what = f"bitrate {value!r}{_from(origin)}"
    raise BusConfigError(f"{what} is not a bit rate: give a whole number of bit/s, e.g. 500000")


def _from(origin: str) -> str:
    return "" if origin == FLAGS else f" from {origin}"


def _no_interface_message(
    config_file: str | os.PathLike[str] | None,
    config_files: Sequence[str] | None,
    context: str | None,
) -> str:
    if config_file is not None:
        files = [os.fspath(config_file)]
    else:
        files = list(default_config_files() if config_files is None else config_files)
    section = f"[{context}] or [default]" if context and context != "default" else "[default]"
    where = files[0] if len(files) == 1 else f"{', '.join(files[:-1])} or {files[-1]}"
    return (
        "no CAN interface given: use -i/--interface, --bus-config FILE, CAN_INTERFACE, "
        f'or "interface =" in {section} of {where}'
    )


def _shut_down_half_built(tb: TracebackType | None) -> None:
    """Shut down the buses whose constructor raised (found in the traceback's frames).

    ``BusABC.__init__`` marks a bus as open; a backend that fails after calling it (as
    ``UdpMulticastBus`` does on a bad group address) leaves an object whose ``__del__`` later
    logs "was not properly shut down". Shutting it down here (errors of a half-built object
    ignored) and marking it shut releases what it holds and keeps that warning away.
    """
    while tb is not None:
        frame = tb.tb_frame
        candidate = frame.f_locals.get("self") if frame.f_code.co_name == "__init__" else None
        if isinstance(candidate, can.BusABC) and not candidate._is_shutdown:
            with contextlib.suppress(Exception):
                candidate.shutdown()
            candidate._is_shutdown = True
        tb = tb.tb_next


def udp_multicast_socket(bus: can.BusABC) -> socket.socket | None:
    """The socket of a python-can udp_multicast bus, None for any other bus.

    python-can does not expose it: it lives at ``bus._multicast._socket``
    (``can.interfaces.udp_multicast.bus.GeneralPurposeUdpMulticastBus``); a python-can that
    keeps it elsewhere gives None."""
    sock = getattr(getattr(bus, "_multicast", None), "_socket", None)
    return sock if isinstance(sock, socket.socket) else None


def enlarge_receive_buffer(bus: can.BusABC, size: int = UDP_RCVBUF_BYTES) -> int:
    """Enlarge a udp_multicast bus's socket receive buffer; return the size the kernel granted.

    python-can has no option for it; the socket is :func:`udp_multicast_socket`'s.
    ``SO_RCVBUFFORCE`` (root) passes ``net.core.rmem_max``; otherwise ``SO_RCVBUF`` is capped
    by it.

    Returns
    -------
    int
        The granted buffer size in bytes (the kernel reports twice the payload size), or 0 when
        the bus exposes no socket.
    """
    sock = udp_multicast_socket(bus)
    if sock is None:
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


#: The types a udp_multicast datagram's ``data`` may have (:func:`unpack_datagram`): msgpack's
#: bin (python-can's senders pack it so), or an array of byte values.
DATAGRAM_DATA_TYPES = (bytes, list)


def unpack_datagram(datagram: bytes, timestamp_s: float) -> can.Message:
    """The frame of a udp_multicast datagram received at ``timestamp_s``: python-can's own
    unpacking (``unpack_message(..., replace={"timestamp": ...}, check=True)``), with one more
    check first.

    python-can builds the message with ``Message(**fields)``, whose ``bytearray(data)`` takes a
    number as a size: a 157-byte datagram with ``"data": 300000000`` made the receiving process
    allocate and zero 300 MB (0.3 s of CPU) before ``check`` refused the length, and a larger
    number exhausts the host's memory. Here ``data`` must be None or one of
    :data:`DATAGRAM_DATA_TYPES` (bounded by the datagram's own size) before a message is made.

    Raises
    ------
    can.CanOperationError
        The datagram is not a CAN message: what python-can's receiver raises, from the
        exception that says why (an undecodable datagram for :func:`vbus.wall.recv_error_kind`,
        not an interface error).
    """
    try:
        fields = msgpack.unpackb(datagram, raw=False)
        if not isinstance(fields, dict):
            raise TypeError(f"a datagram must be a map, got {type(fields).__name__}")
        data = fields.get("data")
        if data is not None and not isinstance(data, DATAGRAM_DATA_TYPES):
            raise TypeError(f"data must be bytes or a list of bytes, got {type(data).__name__}")
        fields["timestamp"] = timestamp_s
        return can.Message(check=True, **fields)
    except Exception as exc:  # as python-can's receiver: whatever msgpack or Message raise
        raise can.CanOperationError("could not unpack received message") from exc


class ScreenedUdpMulticastBus(UdpMulticastBus):
    """python-can's udp_multicast bus whose datagrams are unpacked by :func:`unpack_datagram`.

    A CAN FD frame is delivered also on a bus opened without FD support (``"fd": false``),
    where python-can's receive skips it: skipped there, it was neither counted nor logged by
    the runner (which counts and logs every FD frame as ``fd_frame``), and its ``None`` ended a
    drain of the frames waiting behind it as if the bus were empty.
    """

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        result = self._multicast.recv(timeout)
        if not result:
            return None, False
        datagram, _, timestamp = result
        return unpack_datagram(datagram, timestamp), False


class ScreenedSerialBus(SerialBus):
    """python-can's serial bus, whose garbled frames are undecodable input, not interface
    errors.

    Its receiver raises ``CanOperationError`` without a cause for a frame whose end byte is
    wrong, and ``TypeError`` (``ord()`` of the read that timed out) for one cut short: bytes that
    arrived, which :func:`vbus.wall.recv_error_kind` would take for a failing interface (a peer
    sending nothing else would make the bus gone). Raised here from that error, they are
    undecodable; an error of the port itself (python-can raises it from pyserial's
    ``SerialException``) is raised as it is.

    python-can's receive ignores the caller's timeout and waits the port's (its ``timeout``
    setting, 0.1 s by default) for a frame's first byte, which would hold a runner polling for
    its next 10 ms deadline 0.1 s at every empty read. On a device with a file descriptor (a real
    serial port, a pty) the wait for that byte is the caller's timeout; the rest of a frame is
    read with the port's. A port without one (pyserial's URL ports such as ``loop://``) keeps
    python-can's behaviour.
    """

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        if timeout is not None and not self._readable_within(timeout):
            return None, False
        try:
            return super()._recv_internal(timeout)
        except (TypeError, can.CanOperationError) as exc:
            if exc.__cause__ is not None:
                raise  # the port's own failure
            raise can.CanOperationError(f"garbled frame: {exc}") from exc

    def _readable_within(self, timeout_s: float) -> bool:
        """Whether a byte is there or arrives within ``timeout_s``. True, to read as python-can
        does, where the port has no descriptor to wait on or fails to say: its read then
        raises the port's own error, which python-can turns into an interface error."""
        port = self._ser
        try:
            if port.in_waiting:
                return True
            descriptor = port.fileno()
            readable, _, _ = select.select([descriptor], [], [], max(timeout_s, 0.0))
        except (AttributeError, ValueError, OSError):
            # OSError: pyserial's SerialException, and a URL port's io.UnsupportedOperation.
            return True
        return bool(readable)


#: The bus classes :func:`open_bus` gives a receive of their own: python-can's, and the
#: subclass that replaces them (one method, no state of its own).
_SCREENED: dict[type[can.BusABC], type[can.BusABC]] = {
    UdpMulticastBus: ScreenedUdpMulticastBus,
    SerialBus: ScreenedSerialBus,
}


#: How many sends await their echo at most: udp_multicast queues the echo as it sends, and
#: what awaits its echo is what was sent since the last read. ``vbus.wall.WallRunner`` reads
#: at least every millisecond even when every tick is overdue (``DRAIN_LATE_NS``), and a read
#: goes past our echoes (:meth:`EchoFilterBus.recv`), so at most what one millisecond of
#: back-to-back sends holds awaits (a node that does nothing but send, in process on an
#: in-memory bus: about half this bound; see docs/BENCHMARKS.md). An echo that never comes (a
#: datagram the kernel dropped) is forgotten once this many later sends await theirs (counted
#: in ``EchoFilterBus.echoes_forgotten``).
ECHO_OUTSTANDING_MAX = 256

#: What identifies a frame's echo (:func:`echo_key`): every field udp_multicast carries but the
#: timestamp (its receiver replaces it) and the channel (the marker, compared first).
EchoKey = tuple[int, bool, bool, bool, bool, bool, bool, int, bytes]


def echo_key(msg: can.Message) -> EchoKey:
    """The fields by which an echo is matched to a frame sent (:data:`EchoKey`)."""
    return (
        msg.arbitration_id,
        msg.is_extended_id,
        msg.is_remote_frame,
        msg.is_error_frame,
        msg.is_fd,
        msg.bitrate_switch,
        msg.error_state_indicator,
        msg.dlc,
        bytes(msg.data),
    )


class EchoFilterBus(can.BusABC):
    """Wrap a bus that receives its own frames back (udp_multicast) and drop those echoes.

    An echo is dropped only if it is one: a received frame that carries this bus's marker
    *and* matches a frame this bus sent whose echo is still outstanding.

    Marker: every frame sent carries ``channel = marker``, a random token unique to this bus
    object (udp_multicast transmits ``Message.channel`` in its datagram; its receive side
    replaces only the timestamp). A peer's frame, even with identical id and data, carries the
    peer's marker (or python-can's ``None``) and is always delivered.

    Outstanding sends: the marker is in every datagram, so anyone on the multicast group can
    copy it. Each frame sent is therefore also remembered (:func:`echo_key`, in send order, at
    most :data:`ECHO_OUTSTANDING_MAX`: a lost echo cannot grow the record; the oldest is
    forgotten to make room, counted in :attr:`echoes_forgotten`) until its echo comes back. A
    received frame with our marker that matches no outstanding send is not an echo: it is
    delivered like any stranger's frame (logged, decoded and supervised by the node) and
    counted in :attr:`forged_echoes` (the first one is also a logging warning). What a
    stranger can still have dropped is a marked copy byte-identical to a frame of ours whose
    echo is outstanding: it takes the place of that echo, which then comes in as forged (of
    two identical frames one is delivered and counted), or, if the echo was lost, it is
    dropped in its stead: a frame identical to one this bus sent (and its runner logged).
    The marker alone would hide any frame; the sent frames alone would hide a peer's frame
    whenever it sends the same bytes as we do.

    Cost: one key (a tuple and a copy of the data bytes) and a ``deque.append`` per send; per
    marked frame received one key and a ``deque.remove``, which finds an echo at the front
    (echoes come back in send order) and scans the outstanding sends only for a forgery.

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
        self._inner_send = inner.send
        self.marker = marker or f"vbus{os.getpid()}x{secrets.token_hex(4)}"
        #: Echoes of our own frames received and dropped.
        self.own_echoes_dropped = 0
        #: Received frames with our marker that matched no outstanding send: delivered.
        self.forged_echoes = 0
        #: Sends forgotten unechoed, the oldest, to make room for a new one (at most
        #: :data:`ECHO_OUTSTANDING_MAX` await their echo): sent = echoes dropped + forgotten +
        #: :attr:`outstanding_echoes`.
        self.echoes_forgotten = 0
        # The sends awaiting their echo, oldest first. deque.append and deque.remove are each
        # one step under the GIL, so a send_periodic thread may send while recv runs.
        self._outstanding: collections.deque[EchoKey] = collections.deque(
            maxlen=ECHO_OUTSTANDING_MAX
        )
        self.channel_info = f"{inner.channel_info} (own echo dropped)"
        self._can_protocol = inner.protocol
        # The inner bus is read through its _recv_internal when it keeps python-can's template
        # (recv() is BusABC's, _recv_internal its own): see _recv_one.
        cls = type(inner)
        self._direct = cls.recv is can.BusABC.recv and (
            cls._recv_internal is not can.BusABC._recv_internal
        )
        super().__init__(channel=inner.channel_info)

    @property
    def inner(self) -> can.BusABC:
        """The wrapped bus."""
        return self._inner

    @property
    def outstanding_echoes(self) -> int:
        """Sends whose echo has not come back (yet, or ever: at most
        :data:`ECHO_OUTSTANDING_MAX`)."""
        return len(self._outstanding)

    def send_marked(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send a message that already carries :attr:`marker` as its channel (``WallRunner``
        builds them so): no copy, one test less than :meth:`send`. Its echo is awaited from
        before the inner send, which may deliver it before it returns (udp_multicast queues
        the loopback copy inside ``sendto``, which a ``recv`` in another thread can read); a
        send that raises awaits none."""
        key = echo_key(msg)
        outstanding = self._outstanding
        if len(outstanding) == ECHO_OUTSTANDING_MAX:
            # append() drops the oldest (maxlen) in the same step. (A recv in another thread
            # taking an echo in between makes this count one too many: never one too few.)
            self.echoes_forgotten += 1
        outstanding.append(key)
        try:
            self._inner_send(msg, timeout)
        except BaseException:
            with contextlib.suppress(ValueError):  # its echo came back meanwhile: taken
                outstanding.remove(key)
            raise

    def send(self, msg: can.Message, timeout: float | None = None) -> None:
        """Send ``msg`` marked as ours (the caller's message object is not modified).

        A message that already carries :attr:`marker` as its channel is sent as it is; any
        other is sent as a marked copy.
        """
        marked = msg if msg.channel == self.marker else copy_message(msg, self.marker)
        self.send_marked(marked, timeout)

    def recv(self, timeout: float | None = None) -> can.Message | None:
        """Receive the next frame that is not our own echo (None when ``timeout`` runs out).

        BusABC's generic loop, specialised (when no filters are set on this wrapper): it
        would add a logging call and a filter test to every frame, on the reaction path (frame
        in -> answer out). As there, an echo does not end the wait: the time left is waited.
        Unlike there, an echo read when the time is up (``timeout=0``: a poll) does not end
        the receive either: the frames already waiting behind it are read, without waiting,
        until one is not an echo or none is left (at most the sends outstanding). So None
        means that no frame but our echoes was waiting: a poller told "empty" behind its own
        echoes would send on without reading, and its echoes would pile up past the record
        (:data:`ECHO_OUTSTANDING_MAX`), the oldest forgotten, then delivered as forged.
        """
        if self._filters is not None:
            return super().recv(timeout)
        return self._recv_frame(timeout)

    def _recv_internal(self, timeout: float | None) -> tuple[can.Message | None, bool]:
        # None only if nothing but echoes was there (recv): BusABC.recv then waits again for
        # the time left.
        return self._recv_frame(timeout), False

    def _recv_frame(self, timeout: float | None) -> can.Message | None:
        """The next frame that is not our echo, waiting at most ``timeout`` (:meth:`recv`)."""
        start = monotonic_s()
        left = timeout
        while True:
            msg, echo = self._recv_one(left)
            if not echo:
                return msg
            if timeout is not None:
                left = max(0.0, timeout - (monotonic_s() - start))  # 0: what is waiting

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
            try:
                self._outstanding.remove(echo_key(msg))
            except ValueError:
                self._forged(msg)
                return msg, False
            self.own_echoes_dropped += 1
            return None, True
        return msg, False

    def _forged(self, msg: can.Message) -> None:
        """Count a frame with our marker that matches no outstanding send (warn on the first)."""
        if not self.forged_echoes:
            log.warning(
                "received a frame with this bus's echo marker that matches no frame it sent "
                "(id %s, data %s): delivered as a stranger's frame, further ones only counted",
                f"0x{ident:X}" if type(ident := msg.arbitration_id) is int else repr(ident),
                bytes(msg.data).hex(),
            )
        self.forged_echoes += 1

    def fileno(self) -> int:
        """The inner bus's file descriptor (for ``select``), or -1."""
        return int(self._inner.fileno())

    def shutdown(self) -> None:
        """Shut down the wrapper and the inner bus."""
        super().shutdown()
        self._inner.shutdown()
