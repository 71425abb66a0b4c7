"""Opening buses from flags and python-can config, clear errors, and the udp echo filter."""

from __future__ import annotations

import importlib
import inspect
import queue
import socket
from pathlib import Path

import can
import pytest
from can.interfaces import BACKENDS
from can.interfaces.udp_multicast import UdpMulticastBus

from tests.vbus.multicast_bus import MulticastLike
from vbus.busconfig import (
    NEEDS_CHANNEL,
    BusConfigError,
    EchoFilterBus,
    open_bus,
    resolve_bus_settings,
)


@pytest.fixture(autouse=True)
def _no_user_can_config(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """Keep the developer's ~/.canrc and CAN_* variables out of these tests."""
    for name in ("CAN_INTERFACE", "CAN_CHANNEL", "CAN_BITRATE", "CAN_CONFIG"):
        monkeypatch.delenv(name, raising=False)
    monkeypatch.setenv("HOME", str(tmp_path))
    monkeypatch.setattr(can, "rc", {})


def test_unknown_interface_is_one_clear_line() -> None:
    with pytest.raises(BusConfigError) as info:
        resolve_bus_settings("no_such_adapter", "x")
    message = str(info.value)
    assert "unknown CAN interface 'no_such_adapter'" in message
    assert "socketcan" in message and "\n" not in message


def test_no_interface_at_all(tmp_path: Path) -> None:
    empty = tmp_path / "empty.ini"
    empty.write_text("")
    with pytest.raises(BusConfigError, match="no CAN interface given"):
        resolve_bus_settings(config_file=empty)


def test_missing_channel() -> None:
    with pytest.raises(BusConfigError, match="'socketcan' needs a channel"):
        resolve_bus_settings("socketcan")


def test_unreadable_config_file(tmp_path: Path) -> None:
    with pytest.raises(BusConfigError, match="cannot read bus config file"):
        resolve_bus_settings(config_file=tmp_path / "missing.ini")


def test_a_config_file_not_utf8_is_one_plain_line(tmp_path: Path) -> None:
    # Not Python's codec message ("'utf-8' codec can't decode byte 0xfd in position 35: ...").
    path = tmp_path / "bus.ini"
    path.write_bytes(b"[default]\ninterface = virtual\n# caf\xfd\n")
    with pytest.raises(BusConfigError) as info:
        resolve_bus_settings(config_file=path)
    assert str(info.value) == (
        f"cannot read bus config file {str(path)!r}: not UTF-8 text (byte 0xfd at offset 35)"
    )


def test_bus_that_cannot_be_opened() -> None:
    if hasattr(socket, "AF_CAN"):
        try:
            socket.socket(socket.AF_CAN, socket.SOCK_RAW, socket.CAN_RAW).close()
            pytest.skip("this host has SocketCAN: no guaranteed failure to provoke")
        except OSError:
            pass
    with pytest.raises(BusConfigError, match=r"cannot open socketcan bus channel 'vcan0': "):
        open_bus(resolve_bus_settings("socketcan", "vcan0"))


def test_config_file_and_environment_fill_in(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    config = tmp_path / "can.ini"
    config.write_text("[default]\ninterface = virtual\nchannel = from_file\n")
    bus = open_bus(resolve_bus_settings(config_file=config))
    try:
        assert bus.channel_info.endswith("from_file")
    finally:
        bus.shutdown()
    monkeypatch.setenv("CAN_INTERFACE", "virtual")
    monkeypatch.setenv("CAN_CHANNEL", "from_env")
    bus = open_bus(resolve_bus_settings())
    try:
        assert bus.channel_info.endswith("from_env")
    finally:
        bus.shutdown()
    bus = open_bus(resolve_bus_settings(channel="from_flag"))  # a flag wins over the environment
    try:
        assert bus.channel_info.endswith("from_flag")
    finally:
        bus.shutdown()


def test_echo_filter_drops_own_frames_and_keeps_a_peers_identical_ones() -> None:
    members: list[queue.Queue[can.Message]] = []
    mine = EchoFilterBus(MulticastLike(members))
    peer = EchoFilterBus(MulticastLike(members))
    try:
        frame = can.Message(arbitration_id=0x123, data=b"\x01\x02", is_extended_id=False)
        for _ in range(3):
            mine.send(frame)
            peer.send(frame)  # byte-identical to ours
        received = []
        while (msg := mine.recv(timeout=0.05)) is not None:
            received.append(msg)
        assert len(received) == 3
        assert all(m.channel == peer.marker for m in received)
        assert mine.own_echoes_dropped == 3
        assert frame.channel is None  # the caller's message is not modified
    finally:
        mine.shutdown()
        peer.shutdown()


def test_every_backend_with_no_default_channel_needs_one() -> None:
    # Each importable python-can backend whose bus takes `channel` without a default is named
    # in NEEDS_CHANNEL: without a channel, one line saying so, not a Python argument error.
    required = set()
    for name, (module, cls) in BACKENDS.items():
        try:
            bus_class = getattr(importlib.import_module(module), cls)
        except Exception:  # a backend whose driver library is missing here
            continue
        param = inspect.signature(bus_class.__init__).parameters.get("channel")
        if param is not None and param.default is inspect.Parameter.empty:
            required.add(name)
    assert "kvaser" in required
    assert required <= NEEDS_CHANNEL, sorted(required - NEEDS_CHANNEL)
    with pytest.raises(BusConfigError, match="'kvaser' needs a channel: use -c/--channel"):
        resolve_bus_settings("kvaser")


def test_udp_multicast_without_a_group_names_the_default_it_tried() -> None:
    def no_route(*args: object, **kwargs: object) -> None:
        raise OSError(19, "No such device")

    settings = resolve_bus_settings("udp_multicast")
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(can, "Bus", no_route)
        with pytest.raises(BusConfigError) as caught:
            open_bus(settings)
    message = str(caught.value)
    assert UdpMulticastBus.DEFAULT_GROUP_IPv6 in message and "-c 239.74.163.2" in message
    assert "No such device" in message
