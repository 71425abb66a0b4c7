"""udp_multicast datagrams are unpacked as python-can does, but a number as ``data`` is refused
before anything is allocated for it (:func:`vbus.busconfig.unpack_datagram`).

python-can makes the message with ``Message(**fields)``, whose ``bytearray(data)`` takes a number
as a size: one 157-byte datagram with ``"data": 300000000`` had a brake-ecu on udp_multicast
allocate and zero 300 MB, and 15 of them in 3 s made its ticks up to 389 ms late. No socket is
opened here (the bus's receive is fed by a stand-in for its socket); the netns tier sends such a
datagram to a bus opened by :func:`vbus.busconfig.open_bus`.
"""

from __future__ import annotations

import tracemalloc
from typing import Any

import can
import msgpack
import pytest
from can.interfaces.udp_multicast.utils import pack_message, unpack_message

from vbus.busconfig import ScreenedUdpMulticastBus, unpack_datagram
from vbus.wall import frame_drop_kind, recv_error_kind

MIB = 1 << 20

FRAMES = [
    can.Message(arbitration_id=0xB0, data=bytes(range(8)), is_extended_id=False, channel="x"),
    can.Message(arbitration_id=0x1ABCDEF0, data=b"\x01\x02", is_extended_id=True),
    can.Message(arbitration_id=0x100, data=bytes(64), is_fd=True, bitrate_switch=True),
    can.Message(arbitration_id=0x80, is_error_frame=True, dlc=0),
    can.Message(arbitration_id=0xB0, is_remote_frame=True, is_extended_id=False, dlc=8),
    can.Message(arbitration_id=0x7FF, data=b"", is_extended_id=False),
]

_FIELDS = (
    "timestamp",
    "arbitration_id",
    "is_extended_id",
    "is_remote_frame",
    "is_error_frame",
    "channel",
    "dlc",
    "data",
    "is_fd",
    "bitrate_switch",
    "error_state_indicator",
)


def _fields(msg: can.Message) -> tuple[Any, ...]:
    return tuple(getattr(msg, name) for name in _FIELDS)


def _datagram(**fields: Any) -> bytes:
    """python-can's map of a classic frame, with ``fields`` in place of its own."""
    base = msgpack.unpackb(pack_message(FRAMES[0]), raw=False)
    packed: bytes = msgpack.packb({**base, **fields}, use_bin_type=True)
    return packed


@pytest.mark.parametrize("msg", FRAMES, ids=lambda m: f"{m.arbitration_id:x}")
def test_a_frame_is_unpacked_as_python_can_unpacks_it(msg: can.Message) -> None:
    datagram = pack_message(msg)
    ours = unpack_datagram(datagram, 12.5)
    theirs = unpack_message(datagram, replace={"timestamp": 12.5}, check=True)
    assert _fields(ours) == _fields(theirs)
    assert ours.timestamp == 12.5


def test_data_as_a_list_of_byte_values_is_taken_as_python_can_takes_it() -> None:
    datagram = _datagram(data=[1, 2, 255], dlc=3)
    assert unpack_datagram(datagram, 1.0).data == bytearray(b"\x01\x02\xff")
    assert _fields(unpack_datagram(datagram, 1.0)) == _fields(
        unpack_message(datagram, replace={"timestamp": 1.0}, check=True)
    )


@pytest.mark.parametrize("data", [256 * MIB, 8, 1.5, "abcd", {"a": 1}])
def test_data_that_is_no_byte_string_is_refused_as_undecodable_without_allocating(
    data: object,
) -> None:
    datagram = _datagram(data=data)
    assert len(datagram) < 200
    tracemalloc.start()
    try:
        with pytest.raises(can.CanOperationError, match="could not unpack") as info:
            unpack_datagram(datagram, 1.0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert peak < MIB  # python-can's own unpacking allocates 256 MiB for the first one
    assert isinstance(info.value.__cause__, TypeError)
    # Junk data, not a failing interface: it never counts towards a bus that is gone.
    assert recv_error_kind(info.value) == "undecodable"


@pytest.mark.parametrize(
    "datagram",
    [b"", b"\xc1", msgpack.packb([1, 2]), msgpack.packb({"no_such_field": 1}), b"\x81" * 3000],
)
def test_a_datagram_that_is_no_message_is_undecodable(datagram: bytes) -> None:
    with pytest.raises(can.CanOperationError, match="could not unpack") as info:
        unpack_datagram(datagram, 1.0)
    assert recv_error_kind(info.value) == "undecodable"


class _Socket:
    """Stands in for the bus's multicast socket: hands out the datagrams given."""

    def __init__(self, datagrams: list[bytes]) -> None:
        self.datagrams = datagrams

    def recv(self, timeout: float | None) -> tuple[bytes, str, float] | None:
        return (self.datagrams.pop(0), "peer", 7.25) if self.datagrams else None


def _bus(datagrams: list[bytes], protocol: can.CanProtocol) -> ScreenedUdpMulticastBus:
    bus = ScreenedUdpMulticastBus.__new__(ScreenedUdpMulticastBus)  # no socket: not __init__
    bus._multicast = _Socket(datagrams)
    bus._can_protocol = protocol
    bus._is_shutdown = True  # nothing to shut down
    return bus


def test_the_bus_receives_through_unpack_datagram() -> None:
    fd_frame = pack_message(FRAMES[2])
    bus = _bus(
        [_datagram(data=64 * MIB), pack_message(FRAMES[0]), fd_frame], can.CanProtocol.CAN_FD
    )
    with pytest.raises(can.CanOperationError):
        bus._recv_internal(0.0)
    msg, filtered = bus._recv_internal(0.0)
    assert msg is not None and not filtered
    assert _fields(msg) == _fields(unpack_message(pack_message(FRAMES[0]), {"timestamp": 7.25}))
    msg, _ = bus._recv_internal(0.0)
    assert msg is not None and msg.is_fd
    assert bus._recv_internal(0.0) == (None, False)  # nothing waiting


def test_a_bus_without_fd_delivers_fd_frames_for_the_runner_to_count() -> None:
    # python-can's receive skips them there (None, as if nothing had come): with CAN_CONFIG
    # '{"fd": false}' an ECU given 1053 FD datagrams counted and logged none of them.
    bus = _bus([pack_message(FRAMES[2]), pack_message(FRAMES[1])], can.CanProtocol.CAN_20)
    msg, _ = bus._recv_internal(0.0)
    assert msg is not None and msg.is_fd and frame_drop_kind(msg) == "fd_frame"
    msg, _ = bus._recv_internal(0.0)
    assert msg is not None and msg.arbitration_id == FRAMES[1].arbitration_id
